"""What gives a driver away: the automated Turing judge (`workers.gp.judge.c2st`) run on
one channel at a time, for an agent and every reference driver of its scorecard.

    python -m workers.pipeline.judge_channels workers/rl/pretrained/agent.pt --json

The scorecard's judge sees 10 s windows of D, V, steering and torque together; at 97-100 %
for every agent it cannot say which of them tells. Here each row is one driver and each
column the judge's cross-validated accuracy from the named channels only (50 % = nothing in
them gives the driver away), against the same held-out expert session and with the same
baseline subtraction. The agent drives its own road `--rounds` rounds in both modes; the
reference drivers come from the scorecard's cache (driven once, minutes the first time).

Beside the accuracies, each row has `mean_abs_step`: per channel, the mean |change| from one
0.1 s step to the next within a round, the texture a judge sees (a throttle pumped harder
than the expert's, a steering smoother than the expert's tremor).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from workers.errors import UserError
from workers.gp.judge import CHANNELS, FEATURES, Trace, c2st
from workers.pipeline.checkpoint_cli import checkpoint_parser, parse_checked

# (column, channels): each channel alone, then the trajectory (D and V) and the controls
# (steering and torque), then all four as the scorecard's judge sees them.
SUBSETS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("D", ("D",)),
    ("V", ("V",)),
    ("steering", ("steering",)),
    ("torque", ("torque",)),
    ("D+V", ("D", "V")),
    ("steering+torque", ("steering", "torque")),
    ("all", ("D", "V", "steering", "torque")),
)


def judge_traces(run: Any, ctx: Any) -> tuple[Any, Any, Any]:
    """The judge's three traces: the driver, the held-out expert, the expert's fit session."""
    ref, base = ctx.judge_reference, ctx.expert_fit
    return (Trace(run.station_in_lap, run.round_ids, run.channels()),
            Trace(ref.station_in_lap, ref.round_ids, ref.channels()),
            Trace(base.station_in_lap, base.round_ids, base.channels()))  # fmt: skip


def judge_by_channel(run: Any, ctx: Any, seed: int = 0) -> dict[str, float | None]:
    """The judge's accuracy on `run` (a DriverRun) per SUBSETS column; None where the run
    lacks a channel (a static reference has no controls) or has too few windows."""
    driver, reference, baseline = judge_traces(run, ctx)
    out: dict[str, float | None] = {}
    for name, channels in SUBSETS:
        if not all(c in driver.channels for c in channels) or len(run.station_in_lap) == 0:
            out[name] = None
            continue
        try:
            judge = c2st(driver, reference, baseline, ctx.track_length_m, seed, channels)
        except ValueError:  # too few windows (UserError is one)
            out[name] = None
        else:
            out[name] = judge.accuracy
    return out


def judge_by_feature(run: Any, ctx: Any, seed: int = 0) -> dict[str, dict[str, float | None]]:
    """The judge's accuracy from one feature of one channel (`workers.gp.judge.FEATURES`),
    for every channel of `run`: which statistic of a 10 s window tells the driver."""
    driver, reference, baseline = judge_traces(run, ctx)
    out: dict[str, dict[str, float | None]] = {}
    for name in CHANNELS:
        if name not in driver.channels:
            continue
        row: dict[str, float | None] = {}
        for feature in FEATURES:
            try:
                res = c2st(driver, reference, baseline, ctx.track_length_m, seed, (name,),
                           (feature,))  # fmt: skip
            except ValueError:  # too few windows (UserError is one)
                row[feature] = None
            else:
                row[feature] = res.accuracy
        out[name] = row
    return out


def mean_abs_step(run: Any) -> dict[str, float | None]:
    """Per channel of `run`, the mean |x[t+1] - x[t]| over the steps within each round (a
    step across two rounds is not a step); None for a channel the run lacks or a run
    without two samples in a round."""
    channels = run.channels()
    ids = np.asarray(run.round_ids)
    same = ids[1:] == ids[:-1]
    out: dict[str, float | None] = {}
    for name in CHANNELS:
        if name not in channels or not same.any():
            out[name] = None
            continue
        d = np.diff(np.asarray(channels[name], dtype=np.float64))[same]
        out[name] = float(np.abs(d).mean())
    return out


def table(rows: list[dict[str, Any]]) -> str:
    """Markdown: one row per driver, one column per channel subset."""
    head = ["driver", "kind", *(name for name, _ in SUBSETS)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [r["driver"], r["kind"]]
        cells += ["—" if r[n] is None else f"{100 * r[n]:.1f} %" for n, _ in SUBSETS]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def step_table(rows: list[dict[str, Any]]) -> str:
    """Markdown: the mean |change| per 0.1 s step of each channel, one row per driver."""
    lines = ["| driver | kind | " + " | ".join(f"{c} |Δ|" for c in CHANNELS) + " |",
             "|" + "---|" * (2 + len(CHANNELS))]  # fmt: skip
    for r in rows:
        steps = r.get("mean_abs_step") or {}
        cells = ["—" if steps.get(c) is None else f"{steps[c]:.4f}" for c in CHANNELS]
        lines.append("| " + " | ".join([r["driver"], r["kind"], *cells]) + " |")
    return "\n".join(lines)


def feature_table(rows: list[dict[str, Any]]) -> str:
    """Markdown: one row per driver and channel, one column per window feature."""
    lines = ["| driver | channel | " + " | ".join(FEATURES) + " |",
             "|" + "---|" * (2 + len(FEATURES))]  # fmt: skip
    for r in rows:
        for channel, accs in (r.get("by_feature") or {}).items():
            cells = ["—" if accs.get(f) is None else f"{100 * accs[f]:.0f} %" for f in FEATURES]
            lines.append("| " + " | ".join([r["driver"], channel, *cells]) + " |")
    return "\n".join(lines)


def measure(
    checkpoint: Path, rounds: int, seed: int = 0, by_feature: bool = False
) -> list[dict[str, Any]]:
    """Rows for the checkpoint's agent in both modes, then every reference driver;
    `by_feature` adds each row's `judge_by_feature` (28 more judges per driver)."""
    from workers.pipeline.evaluation import EVAL_ROUNDS, evaluate_checkpoint
    from workers.pipeline.references import run_from_trace
    from workers.pipeline.scorecard import reference_context

    runs = []
    for mode in ("deterministic", "stochastic"):
        ev = evaluate_checkpoint(checkpoint, rounds, mode, seed, fit_gp=False)
        r = ev.result
        runs.append(run_from_trace(r.trace, r.attempt, f"agent ({mode})", r.collisions,
                                   r.rounds_completed))  # fmt: skip
    # The scorecard's references: always EVAL_ROUNDS rounds (its cache key).
    ctx = reference_context(ev.track, ev.layout, ev.layout_seed,
                            int(getattr(ev.config, "expert_seed", 0)), EVAL_ROUNDS)  # fmt: skip
    runs += list(ctx.reference_runs or [])
    rows = []
    for run in runs:
        row = {"driver": run.driver, "kind": run.kind, **judge_by_channel(run, ctx, seed),
               "mean_abs_step": mean_abs_step(run)}  # fmt: skip
        if by_feature:
            row["by_feature"] = judge_by_feature(run, ctx, seed)
        rows.append(row)
    return rows


def main(argv: list[str] | None = None) -> int:
    p = checkpoint_parser(
        "workers.pipeline.judge_channels",
        "The automated judge's accuracy per channel, for an agent and the reference drivers "
        "(synthetic data).",
    )
    p.add_argument("--seed", type=int, default=0, help="driving and judge seed")
    p.add_argument(
        "--by-feature",
        action="store_true",
        help="also the judge from each window feature of each channel alone",
    )
    args = parse_checked(p, argv, min_rounds=2, why="the judge's folds are rounds")
    try:
        rows = measure(args.checkpoint, args.rounds, args.seed, args.by_feature)
    except UserError as exc:
        print(f"judge_channels: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps({"checkpoint": str(args.checkpoint), "rounds": args.rounds,
                          "synthetic": True, "rows": rows}))  # fmt: skip
    else:
        print(table(rows))
        print()
        print(step_table(rows))
        if args.by_feature:
            print()
            print(feature_table(rows))
        print("(synthetic reference drivers; judge: 50 % = indistinguishable)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
