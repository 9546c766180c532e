"""What gives a driver away: the automated Turing judge (`workers.gp.judge.c2st`) run on
one channel at a time, for an agent and every reference driver of its scorecard.

    python -m workers.pipeline.judge_channels workers/rl/pretrained/agent.pt --json

The scorecard's judge sees 10 s windows of D, V, steering and torque together; at 97-100 %
for every agent it cannot say which of them tells. Here each row is one driver and each
column the judge's cross-validated accuracy from the named channels only (50 % = nothing in
them gives the driver away), against the same held-out expert session and with the same
baseline subtraction. The agent drives its own road `--rounds` rounds in both modes; the
reference drivers come from the scorecard's cache (driven once, minutes the first time).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from workers.errors import UserError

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


def judge_by_channel(run: Any, ctx: Any, seed: int = 0) -> dict[str, float | None]:
    """The judge's accuracy on `run` (a DriverRun) per SUBSETS column; None where the run
    lacks a channel (a static reference has no controls) or has too few windows."""
    from workers.gp.judge import Trace, c2st

    ref, base = ctx.judge_reference, ctx.expert_fit
    driver = Trace(run.station_in_lap, run.round_ids, run.channels())
    reference = Trace(ref.station_in_lap, ref.round_ids, ref.channels())
    baseline = Trace(base.station_in_lap, base.round_ids, base.channels())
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


def table(rows: list[dict[str, Any]]) -> str:
    """Markdown: one row per driver, one column per channel subset."""
    head = ["driver", "kind", *(name for name, _ in SUBSETS)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [r["driver"], r["kind"]]
        cells += ["—" if r[n] is None else f"{100 * r[n]:.1f} %" for n, _ in SUBSETS]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def measure(checkpoint: Path, rounds: int, seed: int = 0) -> list[dict[str, Any]]:
    """Rows for the checkpoint's agent in both modes, then every reference driver."""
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
    return [{"driver": run.driver, "kind": run.kind, **judge_by_channel(run, ctx, seed)}
            for run in runs]  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m workers.pipeline.judge_channels",
        description="The automated judge's accuracy per channel, for an agent and the "
        "reference drivers (synthetic data).",
    )
    p.add_argument("checkpoint", type=Path, help="an agent.pt")
    p.add_argument("--rounds", type=int, default=7, help="rounds per mode (default 7)")
    p.add_argument("--seed", type=int, default=0, help="driving and judge seed")
    p.add_argument("--json", action="store_true", help="one JSON object instead of a table")
    args = p.parse_args(argv)
    if args.rounds < 2:
        p.error("--rounds: at least 2 (the judge's folds are rounds)")
    if not args.checkpoint.is_file():
        p.error(f"no checkpoint at {args.checkpoint}")
    try:
        rows = measure(args.checkpoint, args.rounds, args.seed)
    except UserError as exc:
        print(f"judge_channels: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps({"checkpoint": str(args.checkpoint), "rounds": args.rounds,
                          "synthetic": True, "rows": rows}))  # fmt: skip
    else:
        print(table(rows))
        print("(synthetic reference drivers; judge: 50 % = indistinguishable)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
