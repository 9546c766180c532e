"""The automated Turing judge over several expert sessions and evaluation seeds, for an agent
beside every reference driver: does the judge tell the agent better than the participants?

    python -m workers.pipeline.judge_seeds workers/rl/pretrained/agent.pt --seeds 0 1 2 --json

The scorecard's judge (`workers.gp.judge.c2st`) compares a driver with one held-out session
of the expert, and the agent drives with one evaluation seed; an agent's judge moves by
about 5 points with the evaluation seed (README, "The pedal's lag"), as much as the gap
between an agent and the closest participant. Here, for each seed k:
- the reference drivers are the scorecard's for expert seed k (a new synthetic session of
  every participant, a new held-out session of the expert and a new fit session, driven once
  and cached, minutes the first time);
- the agent drives its own road `--rounds` rounds in each mode with evaluation seed k;
- every driver is judged against seed k's held-out session, with the judge's seed k.

Per driver: the accuracy at each seed, their mean and range. Per agent mode and participant:
the paired difference agent − participant at each seed (the same held-out session judges
both), its mean and range, and at how many seeds the agent is judged no better than the
participant is.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from workers.errors import UserError
from workers.gp.judge import c2st
from workers.pipeline.checkpoint_cli import checkpoint_parser, parse_checked
from workers.pipeline.judge_channels import judge_traces

MODES = ("deterministic", "stochastic")
JUDGED_KINDS = ("expert-heldout", "participant", "baseline")  # static rows have no controls


def judge(run: Any, ctx: Any, seed: int) -> float | None:
    """The judge's accuracy on `run` against `ctx`'s held-out session (None: too few
    windows)."""
    try:
        res = c2st(*judge_traces(run, ctx), ctx.track_length_m, seed=seed)
    except ValueError:  # too few windows (UserError is one)
        return None
    return res.accuracy


def measure(
    checkpoint: Path, rounds: int, seeds: list[int], calibrated: bool = False
) -> dict[str, Any]:
    """{"seeds", "experts" (the expert chosen at each seed), "rows", "calibration"}: one row
    per driver (the agent's modes first) with `accuracy` (one per seed), `mean`, `min`,
    `max`. `calibrated`: a third agent row, "agent (calibrated)", samples with the spread
    of each control scaled to the expert's texture (`workers.pipeline.texture`, calibrated
    once on the fit session of the checkpoint's own expert)."""
    from workers.pipeline.evaluation import EVAL_ROUNDS, evaluate_checkpoint
    from workers.pipeline.references import run_from_trace
    from workers.pipeline.scorecard import reference_context

    rows: dict[str, dict[str, Any]] = {}
    experts = []
    calibration: dict[str, Any] | None = None
    for seed in seeds:
        runs = []
        ev = None
        for mode in MODES:
            ev = evaluate_checkpoint(checkpoint, rounds, mode, seed, fit_gp=False)
            r = ev.result
            runs.append(run_from_trace(r.trace, r.attempt, f"agent ({mode})", r.collisions,
                                       r.rounds_completed))  # fmt: skip
        assert ev is not None
        place = (ev.track, ev.layout, ev.layout_seed)
        if calibrated:
            if calibration is None:
                from workers.pipeline.texture import calibrate

                own = int(getattr(getattr(ev, "config", None), "expert_seed", 0))
                fit = reference_context(*place, own, EVAL_ROUNDS).expert_fit
                calibration = calibrate(checkpoint, fit, rounds)
            r = evaluate_checkpoint(checkpoint, rounds, "stochastic", seed, fit_gp=False,
                                    std_scale=calibration["std_scale"]).result  # fmt: skip
            runs.append(run_from_trace(r.trace, r.attempt, "agent (calibrated)", r.collisions,
                                       r.rounds_completed))  # fmt: skip
        # The scorecard's references: always EVAL_ROUNDS rounds (its cache key).
        ctx = reference_context(*place, seed, EVAL_ROUNDS)
        experts.append(ctx.expert_fit.driver)
        runs += [r for r in ctx.reference_runs or [] if r.kind in JUDGED_KINDS]
        for run in runs:
            row = rows.setdefault(run.driver, {"driver": run.driver, "kind": run.kind,
                                               "accuracy": []})  # fmt: skip
            row["accuracy"].append(judge(run, ctx, seed))
    if len(set(experts)) > 1:
        raise UserError(
            f"the expert chosen differs between the seeds ({', '.join(experts)}): the "
            "participants' rows would not be the same drivers; choose other --seeds"
        )
    out = []
    for row in rows.values():
        acc = [a for a in row["accuracy"] if a is not None]
        full = len(acc) == len(seeds)
        row.update(mean=sum(acc) / len(acc) if full else None, min=min(acc) if full else None,
                   max=max(acc) if full else None)  # fmt: skip
        out.append(row)
    return {"seeds": seeds, "experts": experts, "rows": out, "calibration": calibration}


def paired(result: dict[str, Any]) -> list[dict[str, Any]]:
    """Per agent mode and participant: agent − participant at each seed, mean, range, and
    `seeds_no_better` (seeds where the agent's accuracy ≤ the participant's)."""
    rows = result["rows"]
    agents = [r for r in rows if r["kind"] == "agent"]
    people = [r for r in rows if r["kind"] == "participant"]
    out = []
    for a in agents:
        for p in people:
            diffs = [None if x is None or y is None else x - y
                     for x, y in zip(a["accuracy"], p["accuracy"], strict=True)]  # fmt: skip
            known = [d for d in diffs if d is not None]
            full = len(known) == len(diffs)
            out.append({"agent": a["driver"], "participant": p["driver"], "diff": diffs,
                        "mean": sum(known) / len(known) if full else None,
                        "min": min(known) if full else None,
                        "max": max(known) if full else None,
                        "seeds_no_better": sum(d <= 0 for d in known)})  # fmt: skip
    return out


def _pct(x: float | None) -> str:
    return "—" if x is None else f"{100 * x:.1f} %"


def _pts(x: float | None) -> str:
    return "—" if x is None else f"{100 * x:+.1f}"


def table(result: dict[str, Any]) -> str:
    """Markdown: the judge per driver and seed, then the agent against each participant."""
    seeds = result["seeds"]
    head = ["driver", "kind", *(f"seed {s}" for s in seeds), "mean", "range"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in result["rows"]:
        cells = [r["driver"], r["kind"], *(_pct(a) for a in r["accuracy"]), _pct(r["mean"]),
                 f"{_pct(r['min'])} – {_pct(r['max'])}"]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "| agent − participant (points) | " + " | ".join(f"seed {s}" for s in seeds)
              + " | mean | range | seeds no better |", "|" + "---|" * (len(seeds) + 4)]  # fmt: skip
    for p in paired(result):
        cells = [f"{p['agent']} − {p['participant']}", *(_pts(d) for d in p["diff"]),
                 _pts(p["mean"]), f"{_pts(p['min'])} to {_pts(p['max'])}",
                 f"{p['seeds_no_better']} of {len(seeds)}"]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = checkpoint_parser(
        "workers.pipeline.judge_seeds",
        "The automated Turing judge over several expert sessions and evaluation seeds, for "
        "an agent and the reference drivers (synthetic data).",
    )
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2],
                   help="expert and evaluation seeds (default 0 1 2)")  # fmt: skip
    p.add_argument("--calibrated", action="store_true",
                   help="also the agent sampled with each control's spread scaled to the "
                        "expert's texture (workers/pipeline/texture.py)")  # fmt: skip
    args = parse_checked(p, argv, min_rounds=2, why="the judge's folds are rounds")
    if len(set(args.seeds)) != len(args.seeds) or min(args.seeds) < 0:
        p.error("--seeds: distinct seeds of 0 or more, e.g. --seeds 0 1 2")
    try:
        result = measure(args.checkpoint, args.rounds, args.seeds, args.calibrated)
    except UserError as exc:
        print(f"judge_seeds: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps({"checkpoint": str(args.checkpoint), "rounds": args.rounds,
                          "synthetic": True, **result, "paired": paired(result)}))  # fmt: skip
    else:
        print(table(result))
        if result["calibration"] is not None:
            steer, torque = result["calibration"]["std_scale"]
            print(f"calibrated: steering's spread x {steer:.2f}, torque's x {torque:.2f}")
        print("(synthetic reference drivers; judge: 50 % = indistinguishable from the expert)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
