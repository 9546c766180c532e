"""Helpers shared by job kinds (not a kind itself: the leading underscore)."""

from __future__ import annotations

from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from db.models import Driver, GPFit, Layout, Track
from workers.pipeline.report import json_safe

__all__ = ["driver_gp", "expert_of", "json_safe", "latest_expert_fit", "place_ids"]


def place_ids(
    session: Session, track: str, layout: str, seed: int | None
) -> tuple[int, int] | None:
    """(track id, layout id) of a place already in the database, else None."""
    row = session.execute(
        select(Track.id, Layout.id)
        .join(Layout, Layout.track_id == Track.id)
        .where(Track.name == track, Layout.name == layout, Layout.seed == int(seed or 0))
    ).first()
    return None if row is None else (int(row[0]), int(row[1]))


def expert_of(session: Session, track: str, layout: str, seed: int | None) -> Driver | None:
    """The newest expert driver who has drives on this place."""
    from db.models import Drive

    ids = place_ids(session, track, layout, seed)
    if ids is None:
        return None
    return session.scalar(
        select(Driver)
        .join(Drive, Drive.driver_id == Driver.id)
        .where(Driver.expert.is_(True), Drive.layout_id == ids[1])
        .order_by(Driver.id.desc())
        .limit(1)
    )


def latest_expert_fit(session: Session, track: str, layout: str, seed: int | None) -> GPFit | None:
    ids = place_ids(session, track, layout, seed)
    if ids is None:
        return None
    return session.scalar(
        select(GPFit)
        .join(Driver, Driver.id == GPFit.driver_id)
        .where(GPFit.layout_id == ids[1], Driver.expert.is_(True))
        .order_by(GPFit.id.desc())
        .limit(1)
    )


def driver_gp(fit: GPFit) -> Any:
    """The `workers.gp.DriverGP` stored in a GP-fit row (its D and V fits)."""
    from workers.gp import ArcLengthGP
    from workers.gp.driver import DriverGP

    gp = DriverGP(fit.track_length_m)
    gp.D_ = ArcLengthGP.from_bytes(fit.d_model)
    gp.V_ = ArcLengthGP.from_bytes(fit.v_model)
    gp.driver_ = str(fit.summary.get("driver", ""))
    gp.rounds_ = list(fit.summary.get("rounds", []))
    return gp
