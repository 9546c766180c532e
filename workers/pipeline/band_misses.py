"""Where an agent's track position leaves the expert's band, beside every reference driver:
the scorecard's D-in-band split by road section (`workers.gp.band_misses`).

    python -m workers.pipeline.band_misses workers/rl/pretrained/agent.pt --json

The agent drives its own road `--rounds` rounds deterministically (the scorecard's headline
mode); the reference drivers come from the scorecard's cache (driven once, minutes the
first time). Every driver is measured against the band of the checkpoint's expert, so the
`all` rows are the scorecard's "D hetero band" column.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from workers.errors import UserError
from workers.gp.band_misses import SECTIONS, band_misses
from workers.pipeline.checkpoint_cli import checkpoint_parser, parse_checked


def measure(checkpoint: Path, rounds: int, seed: int = 0) -> list[dict[str, Any]]:
    """One row per driver (the agent first): its name, kind and `sections`, a list of
    `SectionMisses.to_dict()` in SECTIONS order."""
    from workers.pipeline.evaluation import EVAL_ROUNDS, band_at, evaluate_checkpoint
    from workers.pipeline.references import run_from_trace
    from workers.pipeline.scorecard import reference_context

    ev = evaluate_checkpoint(checkpoint, rounds, "deterministic", seed, fit_gp=False)
    r = ev.result
    if "D_mean" not in r.band:
        raise UserError("this checkpoint carries no human band; evaluate it on its own road")
    runs = [run_from_trace(r.trace, r.attempt, "agent (deterministic)", r.collisions,
                           r.rounds_completed)]  # fmt: skip
    # The scorecard's references: always EVAL_ROUNDS rounds (its cache key).
    ctx = reference_context(ev.track, ev.layout, ev.layout_seed,
                            int(getattr(ev.config, "expert_seed", 0)), EVAL_ROUNDS)  # fmt: skip
    runs += list(ctx.reference_runs or [])
    rows = []
    for run in runs:
        at = band_at(r.band, run.station_in_lap)
        parts = band_misses(run.D, at["D_mean"], at["D_std"])
        rows.append({"driver": run.driver, "kind": run.kind,
                     "sections": [p.to_dict() for p in parts]})  # fmt: skip
    return rows


def _pct(x: float | None) -> str:
    return "—" if x is None else f"{100 * x:.1f} %"


def _m(x: float | None, sign: bool = False) -> str:
    return "—" if x is None else (f"{x:+.2f}" if sign else f"{x:.2f}")


def table(rows: list[dict[str, Any]]) -> str:
    """Markdown: per driver and section, the share of the lap, the share outside the band,
    the share of the driver's misses, and the deviation from the expert's mean."""
    head = ["driver", "kind", "section", "share of lap", "outside the band",
            "share of misses", "mean dev. m", "sd of dev. m", "expert σ m"]  # fmt: skip
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in rows:
        for p in row["sections"]:
            cells = [row["driver"], row["kind"], p["section"], _pct(p["share"]),
                     _pct(p["out_of_band"]), _pct(p["share_of_misses"]),
                     _m(p["mean_dev_m"], sign=True), _m(p["std_dev_m"]),
                     _m(p["band_std_m"])]  # fmt: skip
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = checkpoint_parser(
        "workers.pipeline.band_misses",
        "Where D leaves the expert's band, by road section, for an agent and the reference "
        "drivers (synthetic data).",
    )
    p.add_argument("--seed", type=int, default=0, help="the evaluation's seed")
    args = parse_checked(p, argv)
    try:
        rows = measure(args.checkpoint, args.rounds, args.seed)
    except UserError as exc:
        print(f"band_misses: {exc}", file=sys.stderr)
        return 2
    if args.json:
        out = {"checkpoint": str(args.checkpoint), "rounds": args.rounds,
               "sections": list(SECTIONS), "synthetic": True, "rows": rows}  # fmt: skip
        print(json.dumps(out))
    else:
        print(table(rows))
        print("(synthetic reference drivers; + is right of the expert's mean)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
