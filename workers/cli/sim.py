"""`drivelab sim`: export the geometry of a track and layout, or draw it."""

from __future__ import annotations

import argparse

from workers.cli._flags import add_place_flags, place_kwargs
from workers.errors import UserError


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("sim", help="simulator geometry: export JSON, render PNG")
    cmds = parser.add_subparsers(dest="sim_command", metavar="SUBCOMMAND", required=True)

    export = cmds.add_parser("export", help="write centerline, edges, obstacles (m) as JSON")
    add_place_flags(export)
    export.add_argument("--out", required=True, metavar="FILE", help="the JSON file to write")
    export.add_argument("--step", type=float, default=2.0, help="polyline spacing (m)")
    export.set_defaults(func=_export)

    render = cmds.add_parser("render", help="draw a top-down PNG of the road")
    add_place_flags(render)
    render.add_argument("--out", required=True, metavar="FILE", help="the PNG file to write")
    render.add_argument(
        "--drive", action="append", default=[], metavar="CSV", help="draw drives from a CSV"
    )
    render.set_defaults(func=_render)


def _export(args: argparse.Namespace) -> int:
    from workers.sim.export import write_geometry

    if args.step <= 0:
        raise UserError("--step must be positive (metres between polyline points)")
    path = write_geometry(args.out, step_m=args.step, **place_kwargs(args))
    print(f"wrote {path}")
    return 0


def _render(args: argparse.Namespace) -> int:
    from workers.sim.render import render_png

    drives = []
    for csv_path in args.drive:
        from workers.human.csvio import read_drives

        for d in read_drives(csv_path):
            drives.append((f"{d.driver} round {d.round}", d["x_m"], d["y_m"]))
    path = render_png(args.out, drives=drives, **place_kwargs(args))
    print(f"wrote {path}")
    return 0
