"""`drivelab gp ...`: fit D(s), V(s) GPs of a driver's demos, plot them, compare two fits."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from workers.errors import UserError


def _progress_bar(desc: str) -> tuple[Any, Any]:
    """A tqdm bar and a progress(fraction, message) callback that drives it."""
    from tqdm import tqdm

    bar = tqdm(total=1000, desc=desc, unit="‰", leave=True, dynamic_ncols=True)

    def progress(fraction: float, message: str) -> None:
        target = round(1000 * min(max(fraction, 0.0), 1.0))
        if target > bar.n:
            bar.update(target - bar.n)
        bar.set_postfix_str(message, refresh=False)

    return bar, progress


def _read_demos(path: str) -> list[Any]:
    """Drives from a CSV file or a folder of CSV files (workers.human's CSV format)."""
    p = Path(path)
    if not p.exists():
        raise UserError(f"{p} does not exist; pass a CSV file or a folder of CSV drives")
    try:
        from workers.human.csvio import read_drives
    except ImportError as exc:
        raise UserError(
            "this drivelab has no CSV reader (workers.human.csvio.read_drives); "
            "use --synthetic-expert instead"
        ) from exc
    files = sorted(p.glob("*.csv")) if p.is_dir() else [p]
    if not files:
        raise UserError(f"no *.csv files in {p}; export drives with the demos page or CLI")
    drives: list[Any] = []
    for f in files:
        drives += list(read_drives(f))
    return drives


def _track_length(drives: list[Any], given: float | None) -> float:
    if given:
        return float(given)
    tracks = sorted({d.track for d in drives})
    if len(tracks) != 1:
        raise UserError(f"drives on several tracks ({', '.join(tracks)}); fit one track at a time")
    from workers.sim import get_track

    try:
        return float(get_track(tracks[0]).length_m)
    except ValueError as exc:
        raise UserError(f"{exc}; or pass --track-length-m") from exc


def _fit(args: argparse.Namespace) -> int:
    from workers.gp import DriverGP

    if args.synthetic_expert:
        from workers.human.synth import default_expert_drives

        drives = default_expert_drives(seed=args.seed)
    elif args.demos:
        drives = _read_demos(args.demos)
    else:
        raise UserError("pass DEMOS (a CSV file or folder) or --synthetic-expert")
    if args.driver:
        drives = [d for d in drives if d.driver == args.driver]
        if not drives:
            raise UserError(f"no drives of driver {args.driver!r} in {args.demos}")
    drivers = sorted({d.driver for d in drives})
    if len(drivers) > 1:
        raise UserError(f"demos of several drivers ({', '.join(drivers)}); choose with --driver")
    length = _track_length(drives, args.track_length_m)
    noise = {"noise": args.noise} if args.noise else {}  # else DriverGP's own default
    fit = DriverGP(length, grid_step_m=args.grid_step_m, **noise)
    bar, progress = _progress_bar("gp fit")
    try:
        fit.fit(drives, progress=progress)
    finally:
        bar.close()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fit.save(str(out))
    summary = fit.summary()
    for name in ("D", "V"):
        s = summary[name]
        print(
            f"{name}: {s['n_points']} points of {s['n_rounds']} rounds, length scale "
            f"{s['length_scale_m']:.1f} m, noise inflation {s['noise_inflation']:.2f}, "
            f"coverage {100 * s['coverage']:.2f} %, median band ±{s['median_band_halfwidth']:.2f}"
        )
    print(f"wrote {out} ({out.stat().st_size / 1024:.0f} KiB)")
    return 0


def _plot(args: argparse.Namespace) -> int:
    from workers.gp import DriverGP
    from workers.gp.plots import figure4, figure5

    fit = DriverGP.load(args.fit)
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    zoom = tuple(args.zoom) if args.zoom else None
    stem = Path(args.fit).stem
    f4 = figure4(fit, out_dir / f"{stem}_fig4_gp.png", zoom_m=zoom)  # type: ignore[arg-type]
    f5 = figure5(
        fit,
        out_dir / f"{stem}_fig5_samples.png",
        n=args.samples,
        seed=args.seed,
        zoom_m=zoom,  # type: ignore[arg-type]
    )
    print(f"wrote {f4}\nwrote {f5}")
    return 0


def _compare(args: argparse.Namespace) -> int:
    from workers.gp import DriverGP, compare

    result = compare(DriverGP.load(args.human), DriverGP.load(args.agent))
    if args.out:
        Path(args.out).write_text(json.dumps(result.to_dict(stride=args.stride)))
    if args.json:
        from workers.pipeline.report import json_safe

        print(json.dumps(json_safe(result.summary())))
        return 0
    for name, s in result.summary().items():
        print(
            f"{name}: inside human band {100 * float(s['fraction_inside']):.1f} %, "
            f"mean |Δmean| {float(s['mean_abs_dmean']):.3f}, KL {float(s['mean_kl']):.3f}, "
            f"W2 {float(s['mean_w2']):.3f}, Hellinger {float(s['mean_hellinger']):.3f}, "
            f"band IoU {float(s['band_iou']):.3f}"
        )
    if args.out:
        print(f"wrote {args.out}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    gp = subparsers.add_parser("gp", help="Gaussian-process fits of D(s) and V(s)")
    sub = gp.add_subparsers(dest="gp_command", metavar="SUBCOMMAND", required=True)

    fit = sub.add_parser("fit", help="fit D(s), V(s) of one driver's demos (CSV) to a file")
    fit.add_argument("demos", nargs="?", metavar="DEMOS", help="CSV file or folder of CSV drives")
    fit.add_argument("--out", required=True, help="output file (.npz)")
    fit.add_argument("--driver", help="fit this driver's drives only")
    fit.add_argument("--track-length-m", type=float, help="default: from the drives' track")
    fit.add_argument(
        "--noise",
        choices=("homoscedastic", "heteroscedastic"),
        default=None,
        help="one noise level along s (the paper's band), or one per station (default: "
        "DriverGP's default)",
    )
    fit.add_argument("--grid-step-m", type=float, default=1.0, help="evaluation grid step")
    fit.add_argument(
        "--synthetic-expert", action="store_true", help="fit the default synthetic expert"
    )
    fit.add_argument("--seed", type=int, default=0, help="seed of the synthetic expert")
    fit.set_defaults(func=_fit)

    plot = sub.add_parser("plot", help="write Figure 4 and Figure 5 style PNGs of a fit")
    plot.add_argument("fit", metavar="FIT", help="file written by `drivelab gp fit`")
    plot.add_argument("--out", default=".", metavar="DIR", help="folder for the PNGs")
    plot.add_argument("--samples", type=int, default=100, help="sample paths in Figure 5")
    plot.add_argument("--seed", type=int, default=0, help="seed of the sample paths")
    plot.add_argument(
        "--zoom", type=float, nargs=2, metavar=("START_M", "END_M"), help="zoom panel range"
    )
    plot.set_defaults(func=_plot)

    cmp_ = sub.add_parser("compare", help="human-likeness of an agent fit along s")
    cmp_.add_argument("human", metavar="HUMAN_FIT", help="the human's fit (drivelab gp fit)")
    cmp_.add_argument("agent", metavar="AGENT_FIT", help="the agent's fit")
    cmp_.add_argument("--out", metavar="FILE", help="write summary and per-s curves as JSON")
    cmp_.add_argument("--json", action="store_true", help="print one JSON object (the summary)")
    cmp_.add_argument("--stride", type=int, default=1, help="keep every n-th grid point")
    cmp_.set_defaults(func=_compare)
