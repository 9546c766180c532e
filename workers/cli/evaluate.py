"""`drivelab evaluate CHECKPOINT`: drive N rounds and compare with the expert's GP band."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from workers.cli._flags import MODES, add_place_flags, place_kwargs
from workers.errors import UserError
from workers.pipeline.evaluation import EVAL_ROUNDS

PRETRAINED = Path(__file__).resolve().parents[1] / "rl" / "pretrained" / "agent.pt"


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "evaluate",
        help="drive a trained agent N rounds and measure how human-like it is",
        description=(
            "Drive the checkpoint's track for N rounds (a crash ends an attempt; the next "
            "starts again from the start line), then report completed rounds, collisions and "
            "the fraction of the agent's D and V points inside the expert's 99 % band."
        ),
    )
    p.add_argument(
        "checkpoint",
        type=Path,
        nargs="?",
        default=None,
        help="a .pt file written by drivelab train",
    )
    p.add_argument(
        "--pretrained",
        action="store_true",
        help=f"evaluate the shipped agent ({PRETRAINED.relative_to(PRETRAINED.parents[3])})",
    )
    p.add_argument(
        "--rounds", type=int, default=EVAL_ROUNDS, help=f"rounds to drive (paper: {EVAL_ROUNDS})"
    )
    p.add_argument(
        "--mode",
        choices=MODES,
        default="deterministic",
        help="deterministic: the mean of the most probable Gaussian (default); stochastic: "
        "sample the mixture policy",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the starts and the sampling")
    add_place_flags(p, default="the checkpoint's, the checkpoint's")
    p.add_argument("--json", action="store_true", help="print one JSON object (the result)")
    p.add_argument(
        "--scorecard",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="rank the agent (both modes) among the reference drivers: held-out expert, "
        "participants, scripted baseline, static traces (default: on with --json; the "
        "references are driven once and cached, minutes the first time)",
    )
    p.add_argument(
        "--out", type=Path, default=None, help="write a PNG of the agent against the expert's band"
    )
    p.set_defaults(func=handle)


def handle(args: argparse.Namespace) -> int:
    from workers.pipeline.evaluation import evaluate_checkpoint
    from workers.pipeline.report import json_safe

    if args.pretrained:
        if args.checkpoint is not None:
            raise UserError("give either a CHECKPOINT or --pretrained, not both")
        if not PRETRAINED.is_file():
            raise UserError(f"no pretrained agent at {PRETRAINED}; train one with drivelab train")
        ckpt = PRETRAINED
    elif args.checkpoint is None:
        raise UserError("name a checkpoint (e.g. out/train/checkpoints/last.pt) or --pretrained")
    else:
        ckpt = args.checkpoint
    with_card = args.json if args.scorecard is None else args.scorecard

    def say(frac: float, text: str) -> None:
        print(f"scorecard references: {text} ({frac:.0%})", file=sys.stderr, flush=True)

    ev = evaluate_checkpoint(ckpt, args.rounds, args.mode, args.seed, **place_kwargs(args),
                             scorecard=with_card, progress=say)  # fmt: skip
    result = ev.result
    if args.out is not None:
        from workers.pipeline.plots import comparison_png

        comparison_png(result, result.band, args.out, title=f"{Path(ckpt).name} ({args.mode})")
    s = result.summary()
    if args.json:
        print(json.dumps(json_safe({"mode": args.mode, "rounds": args.rounds, "track": ev.track,
                                    "layout": ev.layout, **s})))  # fmt: skip
        return 0
    print(f"{ckpt}: {args.rounds} rounds, {args.mode}, on {ev.track}/{ev.layout}")
    print(f"  rounds completed  {s['rounds_completed']}")
    print(f"  collisions        {s['collisions']}   (all ends: {s['end_reasons']})")
    print(f"  D in human band   {s['D_in_band']:.1%}   mean |ΔD| {s['D_mae_m']:.2f} m")
    print(f"  V in human band   {s['V_in_band']:.1%}   mean |ΔV| {s['V_mae_kmh']:.1f} km/h")
    print(f"  speed bias        {s['speed_bias_kmh']:+.1f} km/h (agent − human)")
    if s.get("gp_comparison") is None:
        print("  GP comparison     needs two completed rounds")
    for k, v in (s.get("gp_comparison") or {}).items():
        print(f"  GP {k:<24}{v:.3f}")
    if args.out is not None:
        print(f"  figure            {args.out}")
    if result.scorecard is not None:
        from workers.pipeline.scorecard import table

        print(table(result.scorecard))
    return 0
