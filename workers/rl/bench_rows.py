"""The README's per-seed benchmark rows, from the folders that `python -m workers.rl.bench`
wrote (bench.json and scorecard.json of each run):

    python -m workers.rl.bench_rows "single Gaussian" out/bench17gauss "no RSI" out/bench17rsi1

A folder is one run (bench.json in it) or a `--seeds N` run (seed-K/ folders). Each run
gives two rows, its agent's stochastic and deterministic driving as its scorecard ranked
them. `--validated`: the rows of each run's best validated policy instead
(scorecard_validated.json, or bench.json's copy where the best point was the end; its
minutes and env steps are those of the best point). `--mean`:
one row per folder instead, the mean (range) over its runs of the deterministic driving.
Reads files only: no torch.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

HEADER = (
    "| run | mode | min | env steps | second stage at (min) | rounds of 7 | collisions | "
    "D hetero band | V hetero band | V bias km/h | D var ratio | V var ratio | judge | score | "
    "rank of 9 |"
)
MODES = ("stochastic", "deterministic")
MEAN_HEADER = (
    "| policy | seeds | rounds of 7 | collisions | D hetero band | V hetero band | V bias km/h | "
    "judge | rank of 9 |"
)


def run_folders(folder: Path) -> list[Path]:
    """The runs in a benchmark folder: itself, or its seed-K/ folders in seed order."""
    if (folder / "bench.json").is_file():
        return [folder]
    seeds = [p for p in folder.glob("seed-*") if (p / "bench.json").is_file()]
    return sorted(seeds, key=lambda p: int(p.name.split("-", 1)[1]))


def run_seed(run: Path, bench: dict[str, Any]) -> int | None:
    meta = bench.get("meta") or {}
    seed = meta.get("seed")
    if seed is None and run.name.startswith("seed-"):
        seed = run.name.split("-", 1)[1]
    return None if seed is None else int(seed)


def agent_row(card: list[dict[str, Any]], mode: str) -> dict[str, Any]:
    for row in card:
        if row["kind"] == "agent" and row["driver"].endswith(f"({mode})"):
            return row
    raise ValueError(f"no agent ({mode}) row in the scorecard")


def _cards(folder: Path, validated: bool) -> list[tuple[Path, dict[str, Any], list[Any]]]:
    """(run folder, bench.json, scorecard rows) of each run in the folder."""
    runs = run_folders(folder)
    if not runs:
        raise ValueError(f"{folder}: no bench.json in it or in its seed-K/ folders")
    out = []
    for run in runs:
        bench = json.loads((run / "bench.json").read_text())
        card_file = run / ("scorecard_validated.json" if validated else "scorecard.json")
        if card_file.is_file():
            card = json.loads(card_file.read_text())
        elif validated and bench.get("scorecard_validated"):
            card = bench["scorecard_validated"]  # the best point was the end: the same test
        else:
            why = "the best point was the end" if validated else "the run had --no-scorecard"
            raise ValueError(f"{card_file} is missing: {why}")
        out.append((run, bench, card))
    return out


def mean_row(label: str, folder: Path, validated: bool = False) -> str:
    """The mean (range) over the folder's runs of their deterministic agent rows."""
    agents = [agent_row(card, "deterministic") for _, _, card in _cards(folder, validated)]

    def cell(key: str, fmt: str, unit: str = "") -> str:
        vals = [(100.0 if unit else 1.0) * float(a[key]) for a in agents]
        mean, lo, hi = sum(vals) / len(vals), min(vals), max(vals)
        if lo == hi:
            return fmt.format(mean) + unit
        sep = " to " if fmt.startswith("{:+") else "-"
        return f"{fmt.format(mean)}{unit} ({fmt.format(lo)}{sep}{fmt.format(hi)})"

    cells = [label, str(len(agents)), cell("rounds_completed", "{:.3g}"),
             cell("collisions", "{:.3g}"), cell("D_in_band_hetero", "{:.1f}", " %"),
             cell("V_in_band_hetero", "{:.1f}", " %"), cell("speed_bias_kmh", "{:+.1f}"),
             cell("c2st_accuracy", "{:.1f}", " %"), cell("rank", "{:.1f}")]  # fmt: skip
    return "| " + " | ".join(cells) + " |"


def rows(label: str, folder: Path, validated: bool = False) -> list[str]:
    out = []
    for run, bench, card in _cards(folder, validated):
        seed = run_seed(run, bench)
        name = label if seed is None else f"{label}, seed {seed}"
        switch = (bench.get("stage_switch") or {}).get("minutes")
        when = bench["best_point"] if validated else bench
        for mode in MODES:
            r = agent_row(card, mode)
            cells = [
                name,
                mode,
                f"{when['minutes']:.1f}",
                f"{when['env_steps'] / 1e6:.2f} M",
                "—" if switch is None else f"{switch:.2f}",
                r["rounds_completed"],
                r["collisions"],
                f"{100 * r['D_in_band_hetero']:.1f} %",
                f"{100 * r['V_in_band_hetero']:.1f} %",
                f"{r['speed_bias_kmh']:+.1f}",
                f"{r['D_var_ratio_median']:.2f}",
                f"{r['V_var_ratio_median']:.2f}",
                f"{100 * r['c2st_accuracy']:.1f} %",
                f"{r['score']:.3f}",
                r["rank"],
            ]
            out.append("| " + " | ".join(str(c) for c in cells) + " |")
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m workers.rl.bench_rows",
        description="Print the README's per-seed rows (Markdown) of benchmark folders.",
    )
    p.add_argument("pairs", nargs="+", metavar="LABEL DIR", help="a label and a bench folder")
    p.add_argument("--no-header", action="store_true", help="rows only")
    p.add_argument(
        "--validated", action="store_true", help="the best validated policies' rows instead"
    )
    p.add_argument("--mean", action="store_true", help="one row per folder: the seeds' mean")
    args = p.parse_args(argv)
    if len(args.pairs) % 2:
        p.error("give LABEL DIR pairs, e.g. 'single Gaussian' out/bench17gauss")
    header = MEAN_HEADER if args.mean else HEADER
    lines = [] if args.no_header else [header, "|" + "---|" * header.count(" | ") + "---|"]
    for label, folder in zip(args.pairs[::2], args.pairs[1::2], strict=True):
        try:
            if args.mean:
                lines.append(mean_row(label, Path(folder), args.validated))
            else:
                lines += rows(label, Path(folder), args.validated)
        except KeyError as exc:
            where = "its bench.json or scorecard.json (written by python -m workers.rl.bench)"
            print(f"bench_rows: {folder}: no {exc} in {where}", file=sys.stderr)
            return 2
        except (OSError, ValueError) as exc:
            print(f"bench_rows: {exc}", file=sys.stderr)
            return 2
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
