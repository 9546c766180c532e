"""`drivelab evaluate CHECKPOINT`: drive N rounds and compare with the expert's GP band."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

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
    p.add_argument("--rounds", type=int, default=7, help="rounds to drive (paper: 7)")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument(
        "--deterministic",
        dest="mode",
        action="store_const",
        const="deterministic",
        help="mean of the most probable Gaussian (default)",
    )
    mode.add_argument(
        "--stochastic",
        dest="mode",
        action="store_const",
        const="stochastic",
        help="sample the mixture policy",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--png", type=Path, default=None, help="draw agent vs expert bands here")
    p.set_defaults(func=handle, mode="deterministic")


def handle(args: argparse.Namespace) -> int:
    from workers.rl.evaluate import evaluate_checkpoint

    if args.pretrained:
        if args.checkpoint is not None:
            raise ValueError("give either a CHECKPOINT or --pretrained, not both")
        if not PRETRAINED.is_file():
            raise ValueError(f"no pretrained agent at {PRETRAINED}; train one with drivelab train")
        ckpt = PRETRAINED
    elif args.checkpoint is None:
        raise ValueError("name a checkpoint (e.g. out/train/checkpoints/last.pt) or --pretrained")
    else:
        ckpt = args.checkpoint
    result = evaluate_checkpoint(ckpt, args.rounds, args.mode, args.seed, args.png)
    s = result.summary()
    if args.json:
        print(json.dumps({"mode": args.mode, "rounds": args.rounds, **s}))
        return 0
    print(f"{ckpt}: {args.rounds} rounds, {args.mode}")
    print(f"  rounds completed  {s['rounds_completed']}")
    print(f"  collisions        {s['collisions']}   (all ends: {s['end_reasons']})")
    print(f"  D in human band   {s['D_in_band']:.1%}   mean |ΔD| {s['D_mae_m']:.2f} m")
    print(f"  V in human band   {s['V_in_band']:.1%}   mean |ΔV| {s['V_mae_kmh']:.1f} km/h")
    print(f"  speed bias        {s['speed_bias_kmh']:+.1f} km/h (agent − human)")
    if s.get("gp_comparison") is None:
        print("  GP comparison     needs two completed rounds")
    for k, v in (s.get("gp_comparison") or {}).items():
        print(f"  GP {k:<24}{v:.3f}")
    if args.png is not None:
        print(f"  figure            {args.png}")
    return 0
