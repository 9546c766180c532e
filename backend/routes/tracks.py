from __future__ import annotations

import json
from functools import lru_cache
from typing import Annotated

from fastapi import APIRouter, Query
from fastapi.responses import Response

from backend.errors import field_error, not_found
from backend.schemas import LayoutOut, TrackOut

router = APIRouter(tags=["tracks"])


@router.get("/tracks", response_model=list[TrackOut])
def list_tracks() -> list[TrackOut]:
    from workers.sim import TRACKS, get_track

    return [TrackOut(name=n, length_m=get_track(n).length_m) for n in TRACKS]


@router.get("/tracks/{name}", response_model=TrackOut)
def get_track_info(name: str) -> TrackOut:
    from workers.sim import TRACKS, get_track

    if name not in TRACKS:
        raise not_found("track", repr(name), ["path", "name"])
    return TrackOut(name=name, length_m=get_track(name).length_m)


@router.get("/layouts", response_model=list[LayoutOut])
def list_layouts() -> list[LayoutOut]:
    from workers.sim import LAYOUTS

    return [LayoutOut(name=n) for n in LAYOUTS]


@lru_cache(maxsize=32)
def _geometry_json(name: str, layout: str, layout_seed: int | None) -> bytes:
    # Slow to build (the whole track sampled), the same every time: tracks and layouts are data.
    from workers.sim.export import geometry_dict

    return json.dumps(geometry_dict(name, layout, layout_seed), separators=(",", ":")).encode()


@router.get(
    "/tracks/{name}/geometry",
    responses={200: {"content": {"application/json": {"schema": {"type": "object"}}}}},
)
def geometry(
    name: str,
    layout: Annotated[str, Query(max_length=64)] = "none",
    layout_seed: Annotated[int | None, Query(ge=0, le=2**31 - 1)] = None,
) -> Response:
    """Centerline, road edges, lane divider and obstacle polygons, in metres."""
    from workers.sim import LAYOUTS, TRACKS

    if name not in TRACKS:
        raise not_found("track", repr(name), ["path", "name"])
    if layout not in LAYOUTS:
        raise field_error(
            ["query", "layout"], f"unknown layout; choose one of {', '.join(LAYOUTS)}", layout
        )
    return Response(_geometry_json(name, layout, layout_seed), media_type="application/json")
