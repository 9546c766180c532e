"""Geometry export: the road and its obstacles in metres, for other programs and the web."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from workers.sim.layouts import get_layout
from workers.sim.track import HALF_ROAD_M, LANE_WIDTH_M, Arc
from workers.sim.tracks import get_track

EXPORT_STEP_M = 2.0  # polyline spacing; arcs this fine sag by < 3 mm at 150 m radius
FORMAT_VERSION = 1


def geometry_dict(
    track: str, layout: str = "none", layout_seed: int | None = None, step_m: float = EXPORT_STEP_M
) -> dict[str, Any]:
    """Centerline, both road edges, lane divider and obstacle polygons, all in metres.

    Polylines are closed loops sampled every `step_m` metres of station (the first point
    is not repeated at the end); `pieces` lists the exact straights and arcs.
    """
    t = get_track(track)
    lay = get_layout(layout, t, layout_seed)

    def line(d: float) -> list[list[float]]:
        return np.round(t.sample(step_m, d)[:, :2], 4).tolist()

    center = t.sample(step_m, 0.0)
    return {
        "format_version": FORMAT_VERSION,
        "units": "m",
        "track": t.name,
        "description": t.description,
        "length_m": t.length_m,
        "lane_width_m": LANE_WIDTH_M,
        "step_m": step_m,
        "pieces": [
            {"kind": "arc", "radius_m": p.radius_m, "angle_deg": p.angle_deg}
            if isinstance(p, Arc)
            else {"kind": "straight", "length_m": p.length_m}
            for p in t.pieces
        ],
        "stations_m": np.round(np.arange(len(center)) * step_m, 4).tolist(),
        "centerline": np.round(center[:, :2], 4).tolist(),
        "headings_rad": np.round(center[:, 2], 6).tolist(),
        "lane_divider": np.round(center[:, :2], 4).tolist(),
        "right_edge": line(HALF_ROAD_M),
        "left_edge": line(-HALF_ROAD_M),
        "layout": lay.name,
        "layout_seed": lay.seed,
        "obstacles": [
            {
                "station_m": o.station_m,
                "lane": o.lane,
                "polygon": np.round(poly, 4).tolist(),
            }
            for o, poly in zip(lay.obstacles, lay.polygons, strict=True)
        ],
    }


def write_geometry(path: str | Path, **kwargs: Any) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(geometry_dict(**kwargs)))
    return path
