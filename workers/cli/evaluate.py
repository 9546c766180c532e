"""`drivelab evaluate CHECKPOINT`: drive N rounds on any road and compare with the expert's
GP band; every barricade met is passed or hit (`workers.pipeline.barricades`)."""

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


def _std_scale(text: str) -> float | tuple[float, float]:
    """`--std-scale`: one factor (`0.5`) or one per control (`1.0,0.5`: steering, torque)."""
    parts = text.split(",")
    try:
        values = [float(x) for x in parts]
    except ValueError:
        values = []
    if len(values) not in (1, 2):
        raise argparse.ArgumentTypeError(
            f"{text!r}: one factor (e.g. 0.5) or two, steering's and torque's (e.g. 1.0,0.5)"
        )
    return values[0] if len(values) == 1 else (values[0], values[1])


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "evaluate",
        help="drive a trained agent N rounds and measure how human-like it is",
        description=(
            "Drive N rounds on any track and layout (default: the checkpoint's; a crash ends "
            "an attempt, the next starts again from the start line, or at a random place "
            "with --random-starts), then report completed rounds, collisions, barricades "
            "passed and hit, and the fraction of the agent's D and V points inside the "
            "expert's 99 % band. On another road than the checkpoint's the expert is the "
            "synthetic one of that road (driven once and cached, about a minute the first time)."
        ),
    )
    # A mistake in the flags is one line, as every user mistake is (not usage + error).
    p.error = lambda message: p.exit(2, f"{p.prog}: error: {message}\n")  # type: ignore[method-assign]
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
    p.add_argument(
        "--std-scale",
        type=_std_scale,
        default=1.0,
        metavar="S or STEERING,TORQUE",
        help="stochastic driving (and the scorecard's): sample with the policy's standard "
        "deviations times this, one factor or one per control (default 1: as learned)",
    )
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
        "--random-starts",
        action="store_true",
        help="start every attempt at a random station of the right lane, at the expert's "
        "mean speed there (seeded by --seed)",
    )
    p.add_argument(
        "--human-band",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="on another road than the checkpoint's, drive that road's synthetic expert for "
        "the human band (default: on; minutes once per road, then cached); --no-human-band "
        "counts collisions and barricades only",
    )
    p.add_argument(
        "--out", type=Path, default=None, help="write a PNG of the agent against the expert's band"
    )
    p.add_argument(
        "--curvature-plot",
        type=Path,
        default=None,
        help="write a PNG of the barricades passed and hit against the road's local curvature",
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

    if args.out is not None and not args.human_band:
        raise UserError("--out draws the agent against the human band: drop --no-human-band")
    bars = _Bars()
    try:
        ev = evaluate_checkpoint(ckpt, args.rounds, args.mode, args.seed, **place_kwargs(args),
                                 scorecard=with_card, progress=bars,
                                 random_starts=args.random_starts,
                                 human_band=args.human_band,
                                 std_scale=args.std_scale)  # fmt: skip
    finally:
        bars.close()
    result = ev.result
    if args.curvature_plot is not None:
        from workers.pipeline.plots import barricades_curvature_png

        barricades_curvature_png(result.barricades, args.curvature_plot,
                                 title=f"{Path(ckpt).name} on {ev.track}/{ev.layout}/"
                                 f"{ev.layout_seed} ({args.mode})",
                                 attempts=result.attempts)  # fmt: skip
    if args.out is not None:
        from workers.pipeline.plots import comparison_png

        comparison_png(result, result.band, args.out, title=f"{Path(ckpt).name} ({args.mode})")
    s = result.summary()
    if args.json:
        print(json.dumps(json_safe({"mode": args.mode, "rounds": args.rounds, "track": ev.track,
                                    "layout": ev.layout, "layout_seed": ev.layout_seed,
                                    "random_starts": args.random_starts,
                                    "std_scale": args.std_scale,
                                    "band_source": result.band.get("source"), **s})))  # fmt: skip
        return 0
    starts = "random starts" if args.random_starts else "from the start line"
    factors = args.std_scale if isinstance(args.std_scale, tuple) else (args.std_scale,)
    noise = f" (std x {', '.join(f'{f:g}' for f in factors)})" if set(factors) != {1.0} else ""
    print(f"{ckpt}: {args.rounds} rounds, {args.mode}{noise}, {starts}, on {ev.track}/"
          f"{ev.layout} (layout seed {ev.layout_seed})")  # fmt: skip
    print(f"  human band        {result.band.get('source')}")
    print(f"  rounds completed  {s['rounds_completed']}")
    print(f"  collisions        {s['collisions']}   (all ends: {s['end_reasons']})")
    print(
        f"  barricades        {s['barricades_passed']} passed, {s['barricades_hit']} hit, "
        f"of {s['barricades_total']} met"
        + (f"; {s['barricades_missed']} never reached" if s.get("barricades_missed") else "")
    )
    for a in s.get("attempts") or []:
        if a["reason"] != "rounds_completed":
            print(
                f"    attempt {a['attempt'] + 1} ended {a['reason']} at {a['station_m']:.0f} m, "
                f"|κ| {a['curvature_1pm']:.4f} 1/m, {a['speed_kmh']:.0f} km/h"
            )
    for r in s["barricades"]:
        if r["hit"]:
            print(
                f"    hit #{r['index']} at {r['station_m']:.0f} m (round {r['round'] + 1}), "
                f"|κ| {r['curvature_1pm']:.4f} 1/m, {r['speed_kmh']:.0f} km/h"
            )
    print(f"  D in human band   {s['D_in_band']:.1%}   mean |ΔD| {s['D_mae_m']:.2f} m")
    print(f"  V in human band   {s['V_in_band']:.1%}   mean |ΔV| {s['V_mae_kmh']:.1f} km/h")
    print(f"  speed bias        {s['speed_bias_kmh']:+.1f} km/h (agent − human)")
    if s.get("gp_comparison") is None:
        print("  GP comparison     needs two completed rounds")
    for k, v in (s.get("gp_comparison") or {}).items():
        print(f"  GP {k:<24}{v:.3f}")
    if args.out is not None:
        print(f"  figure            {args.out}")
    if args.curvature_plot is not None:
        print(f"  curvature figure  {args.curvature_plot}")
    if result.scorecard is not None:
        from workers.pipeline.scorecard import table

        print(table(result.scorecard))
    return 0


class _Bars:
    """progress(fraction, text) as tqdm bars on stderr: one per phase of long work (the new
    road's synthetic expert, the scorecard's references); none when all is cached."""

    def __init__(self) -> None:
        self.bar: Any = None
        self.last = 0.0

    def __call__(self, fraction: float, text: str) -> None:
        from tqdm import tqdm

        if self.bar is None or fraction < self.last - 1e-9:
            self.close()
            self.bar = tqdm(total=1000, desc="preparing", unit="‰", file=sys.stderr,
                            dynamic_ncols=True)  # fmt: skip
        target = round(1000 * min(max(fraction, 0.0), 1.0))
        if target > self.bar.n:
            self.bar.update(target - self.bar.n)
        self.bar.set_postfix_str(text, refresh=True)
        self.last = fraction

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
        self.last = 0.0
