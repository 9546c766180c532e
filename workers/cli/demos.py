"""`drivelab demos`: synthesize, import, export and plot human driving data."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from workers.cli._flags import add_place_flags, place_kwargs
from workers.errors import UserError

BAR_FORMAT = "{desc}: {percentage:3.0f}%|{bar}| {elapsed}<{remaining} {postfix}"


def default_demos_dir() -> Path:
    """`demos/` in the data folder: DRIVELAB_HOME, default ~/.drivelab (db.engine owns it)."""
    from db.engine import StoreSettings

    return StoreSettings().home_dir / "demos"


def register(sub: argparse._SubParsersAction) -> None:
    from workers.human.profiles import (
        DEFAULT_PROFILES,
        SESSION_PARTICIPANTS,
        SESSION_PRACTICE_ROUNDS,
        SESSION_ROUNDS,
    )

    parser = sub.add_parser("demos", help="human driving data: synth, import, export, plot")
    cmds = parser.add_subparsers(dest="demos_command", metavar="SUBCOMMAND", required=True)

    synth = cmds.add_parser("synth", help="record synthetic participants in the simulator")
    synth.add_argument("--out", required=True, metavar="DIR", help="folder for the CSV files")
    synth.add_argument(
        "--participants",
        type=int,
        default=SESSION_PARTICIPANTS,
        help=f"how many (1-{len(DEFAULT_PROFILES)}, default {SESSION_PARTICIPANTS})",
    )
    synth.add_argument(
        "--rounds", type=int, default=SESSION_ROUNDS,
        help=f"recorded rounds each (default {SESSION_ROUNDS})",
    )  # fmt: skip
    synth.add_argument(
        "--practice", type=int, default=SESSION_PRACTICE_ROUNDS,
        help=f"practice rounds first (default {SESSION_PRACTICE_ROUNDS})",
    )  # fmt: skip
    add_place_flags(synth)
    synth.add_argument("--seed", type=int, default=0, help="seed of the sessions (default 0)")
    synth.add_argument(
        "--lookahead-m", type=float, default=None, metavar="M",
        help="participants know the road only this far ahead (default: the whole layout)",
    )  # fmt: skip
    synth.set_defaults(func=_synth)

    imp = cmds.add_parser("import", help="validate a CSV of drives and add it to a folder")
    imp.add_argument("file", metavar="FILE", help="a CSV file of drives (drivelab's columns)")
    imp.add_argument(
        "--out", default=None, metavar="DIR",
        help="folder to add it to (default: demos/ in DRIVELAB_HOME, ~/.drivelab)",
    )  # fmt: skip
    imp.set_defaults(func=_import)

    exp = cmds.add_parser("export", help="write drives of a folder (filtered) to one CSV")
    exp.add_argument("source", metavar="DEMOS", help="CSV file or folder of CSV files")
    exp.add_argument("--out", required=True, metavar="FILE", help="the CSV file to write")
    exp.add_argument("--driver", default=None, help="one driver ('expert' reads expert.json)")
    exp.add_argument(
        "--round", type=int, action="append", default=None, help="this round only (repeatable)"
    )
    exp.add_argument("--no-practice", action="store_true", help="leave practice rounds out")
    exp.set_defaults(func=_export)

    plot = cmds.add_parser("plot", help="PNG of D(s) and V(s) of every round")
    plot.add_argument("source", metavar="DEMOS", help="CSV file or folder of CSV files")
    plot.add_argument("--out", required=True, metavar="FILE", help="the PNG file to write")
    plot.add_argument("--driver", default=None, help="one driver ('expert' reads expert.json)")
    plot.add_argument("--no-practice", action="store_true", help="leave practice rounds out")
    plot.set_defaults(func=_plot)


def _synth(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from workers.human.csvio import write_drives
    from workers.human.expert import select_expert
    from workers.human.profiles import get_profiles
    from workers.human.synth import synthesize

    profiles = get_profiles(args.participants)
    out = Path(args.out)
    with tqdm(total=100, desc="driving", unit="%", bar_format=BAR_FORMAT) as bar:

        def progress(frac: float, msg: str) -> None:
            bar.set_postfix_str(msg, refresh=False)
            bar.update(round(frac * 100, 1) - bar.n)

        drives = synthesize(profiles, practice_rounds=args.practice, rounds=args.rounds,
                            seed=args.seed, progress=progress, lookahead_m=args.lookahead_m,
                            **place_kwargs(args))  # fmt: skip
    for p in profiles:
        write_drives([d for d in drives if d.driver == p.name], out / f"{p.name}.csv")
    choice = select_expert(drives)
    (out / "expert.json").write_text(json.dumps(choice.to_dict(), indent=2))
    for s in choice.scores:
        print(f"{s.driver}: lane-keeping RMS {s.lane_keeping_rms_m:.3f} m"
              f"{'' if s.eligible else ' (incomplete rounds)'}")  # fmt: skip
    print(f"expert: {choice.driver}; wrote {len(drives)} rounds to {out}/ (synthetic data)")
    return 0


def _import(args: argparse.Namespace) -> int:
    from workers.human.csvio import read_drives, write_drives

    drives = read_drives(args.file)  # raises with line and problem; nothing written then
    out = Path(args.out) if args.out is not None else default_demos_dir()
    name = Path(args.file).stem
    target = out / f"{name}.csv"
    if target.exists():
        raise UserError(f"{target} exists already; rename the file or pick another --out")
    write_drives(drives, target)
    drivers = sorted({d.driver for d in drives})
    print(f"imported {len(drives)} rounds of {', '.join(drivers)} into {target}")
    return 0


def _select(args: argparse.Namespace):
    from workers.human.csvio import read_drives

    drives = read_drives(args.source)
    driver = args.driver
    if driver == "expert":
        src = Path(args.source)
        expert_file = (src if src.is_dir() else src.parent) / "expert.json"
        if not expert_file.exists():
            raise UserError(f"no {expert_file}: run `drivelab demos synth` or name the driver")
        driver = json.loads(expert_file.read_text())["expert"]
    if driver is not None:
        drives = [d for d in drives if d.driver == driver]
        if not drives:
            raise UserError(f"no rounds of driver {driver!r} in {args.source}")
    if getattr(args, "round", None):
        drives = [d for d in drives if d.round in args.round]
    if args.no_practice:
        drives = [d for d in drives if not d.practice]
    if not drives:
        raise UserError("the filters leave no rounds")
    return drives


def _export(args: argparse.Namespace) -> int:
    from workers.human.csvio import write_drives

    drives = _select(args)
    write_drives(drives, args.out)
    print(f"wrote {len(drives)} rounds to {args.out}")
    return 0


def _plot(args: argparse.Namespace) -> int:
    from workers.human.plots import plot_rounds

    drives = _select(args)
    path = plot_rounds(drives, args.out)
    print(f"wrote {path}")
    return 0
