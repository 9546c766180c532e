"""`drivelab sim`: export the geometry of a track and layout, or draw it."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("sim", help="simulator geometry: export JSON, render PNG")
    cmds = parser.add_subparsers(dest="sim_command", metavar="SUBCOMMAND", required=True)

    def road_args(p: argparse.ArgumentParser) -> None:
        p.add_argument("--track", default="paper", help="track name (paper, gen314)")
        p.add_argument("--layout", default="paper17", help="obstacle layout name")
        p.add_argument("--layout-seed", type=int, default=None, help="seed of generated layouts")

    export = cmds.add_parser("export", help="write centerline, edges, obstacles (m) as JSON")
    road_args(export)
    export.add_argument("--json", required=True, metavar="FILE", help="output JSON file")
    export.add_argument("--step", type=float, default=2.0, help="polyline spacing (m)")
    export.set_defaults(func=_export)

    render = cmds.add_parser("render", help="draw a top-down PNG of the road")
    road_args(render)
    render.add_argument("--png", required=True, metavar="FILE", help="output PNG file")
    render.add_argument(
        "--drive", action="append", default=[], metavar="CSV", help="draw drives from a CSV"
    )
    render.set_defaults(func=_render)


def _export(args: argparse.Namespace) -> int:
    from workers.sim.export import write_geometry

    if args.step <= 0:
        raise ValueError("--step must be positive (metres between polyline points)")
    path = write_geometry(
        args.json, track=args.track, layout=args.layout, layout_seed=args.layout_seed,
        step_m=args.step,
    )  # fmt: skip
    print(f"wrote {path}")
    return 0


def _render(args: argparse.Namespace) -> int:
    from workers.sim.render import render_png

    drives = []
    for csv_path in args.drive:
        from workers.human.csvio import read_drives

        for d in read_drives(csv_path):
            drives.append((f"{d.driver} round {d.round}", d["x_m"], d["y_m"]))
    path = render_png(args.png, args.track, args.layout, args.layout_seed, drives)
    print(f"wrote {path}")
    return 0
