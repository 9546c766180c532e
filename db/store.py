"""Writing and reading domain records: drives, tracks, layouts, drivers, GP fits.

Samples of a drive are one compressed npz blob (float64 columns): about 10 bytes a sample,
read back whole, while the row's columns (driver, source, round, practice) stay queryable.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from sqlalchemy import Select, select
from sqlalchemy.orm import Session

from db.models import Drive, Driver, Layout, Track
from workers.human.drive import COLUMNS
from workers.human.drive import Drive as DriveRecord

SOURCE_TO_DRIVER_KIND = {
    "person": "person",
    "synthetic": "synthetic",
    "agent": "agent",
    "import": "import",
}


def pack_samples(samples: dict[str, np.ndarray]) -> bytes:
    buf = io.BytesIO()
    np.savez_compressed(buf, **{c: np.asarray(samples[c], dtype=np.float64) for c in COLUMNS})
    return buf.getvalue()


def unpack_samples(blob: bytes) -> dict[str, np.ndarray]:
    with np.load(io.BytesIO(blob), allow_pickle=False) as z:
        return {c: np.asarray(z[c], dtype=np.float64) for c in COLUMNS}


def get_or_create_track(session: Session, name: str, length_m: float) -> Track:
    track = session.scalar(select(Track).where(Track.name == name))
    if track is None:
        track = Track(name=name, length_m=float(length_m))
        session.add(track)
        session.flush()
    return track


def get_or_create_layout(
    session: Session, track_name: str, layout_name: str, seed: int | None, length_m: float
) -> Layout:
    track = get_or_create_track(session, track_name, length_m)
    seed_v = int(seed or 0)
    layout = session.scalar(
        select(Layout).where(
            Layout.track_id == track.id, Layout.name == layout_name, Layout.seed == seed_v
        )
    )
    if layout is None:
        layout = Layout(track_id=track.id, name=layout_name, seed=seed_v)
        session.add(layout)
        session.flush()
    return layout


def get_or_create_driver(
    session: Session, name: str, kind: str, profile: dict[str, Any] | None = None
) -> Driver:
    driver = session.scalar(select(Driver).where(Driver.name == name))
    if driver is None:
        driver = Driver(name=name, kind=kind, profile=profile or {}, expert=False)
        session.add(driver)
        session.flush()
    return driver


def track_length(track_name: str) -> float:
    from workers.sim import get_track

    return float(get_track(track_name).length_m)


def save_drive(
    session: Session,
    record: DriveRecord,
    *,
    length_m: float | None = None,
    run_id: int | None = None,
    evaluation_id: int | None = None,
    content_sha256: str | None = None,
) -> Drive:
    """Store one drive record inside the caller's transaction (`content_sha256`: of the
    uploaded file it came from)."""
    if length_m is None:
        length_m = track_length(record.track)
    layout = get_or_create_layout(
        session, record.track, record.layout, record.layout_seed, length_m
    )
    driver = get_or_create_driver(
        session, record.driver, SOURCE_TO_DRIVER_KIND.get(record.source, record.source)
    )
    s = record.samples
    n = len(record)
    row = Drive(
        driver_id=driver.id,
        layout_id=layout.id,
        source=record.source,
        round=int(record.round),
        practice=bool(record.practice),
        n_samples=n,
        duration_s=float(s["t_s"][-1] - s["t_s"][0]) if n else 0.0,
        distance_m=float(s["s_m"][-1] - s["s_m"][0]) if n else 0.0,
        samples=pack_samples(s),
        meta=dict(record.meta),
        run_id=run_id,
        evaluation_id=evaluation_id,
        content_sha256=content_sha256,
    )
    session.add(row)
    session.flush()
    return row


def load_drive(session: Session, drive: Drive) -> DriveRecord:
    layout = session.get(Layout, drive.layout_id)
    assert layout is not None
    track = session.get(Track, layout.track_id)
    driver = session.get(Driver, drive.driver_id)
    assert track is not None and driver is not None
    return DriveRecord(
        track=track.name,
        layout=layout.name,
        driver=driver.name,
        source=drive.source,
        round=drive.round,
        samples=unpack_samples(drive.samples),
        practice=drive.practice,
        layout_seed=layout.seed,
        meta={str(k): str(v) for k, v in (drive.meta or {}).items()},
    )


def load_drives(session: Session, drive_ids: Sequence[int]) -> list[DriveRecord]:
    rows = session.scalars(select(Drive).where(Drive.id.in_(list(drive_ids))).order_by(Drive.id))
    return [load_drive(session, d) for d in rows]


@dataclass(frozen=True)
class DriveFilter:
    """Which drives: every field given must match (the API's query and the jobs' both)."""

    track: str | None = None
    layout: str | None = None
    driver: str | None = None
    driver_id: int | None = None
    source: str | None = None
    round: int | None = None
    practice: bool | None = None  # None: both
    run_id: int | None = None


def drive_query(f: DriveFilter, *columns: Any) -> Select[Any]:
    """`select(Drive, *columns)` over drives joined to their driver, layout and track,
    narrowed by `f` (columns: e.g. `Driver.name, Track.name` for an answer)."""
    q = (
        select(Drive, *columns)
        .join(Driver, Driver.id == Drive.driver_id)
        .join(Layout, Layout.id == Drive.layout_id)
        .join(Track, Track.id == Layout.track_id)
    )
    if f.track is not None:
        q = q.where(Track.name == f.track)
    if f.layout is not None:
        q = q.where(Layout.name == f.layout)
    if f.driver is not None:
        q = q.where(Driver.name == f.driver)
    if f.driver_id is not None:
        q = q.where(Drive.driver_id == f.driver_id)
    if f.source is not None:
        q = q.where(Drive.source == f.source)
    if f.round is not None:
        q = q.where(Drive.round == f.round)
    if f.practice is not None:
        q = q.where(Drive.practice.is_(f.practice))
    if f.run_id is not None:
        q = q.where(Drive.run_id == f.run_id)
    return q


def find_drives(
    session: Session,
    *,
    track: str | None = None,
    layout: str | None = None,
    driver: str | None = None,
    source: str | None = None,
    include_practice: bool = False,
) -> list[Drive]:
    f = DriveFilter(
        track=track,
        layout=layout,
        driver=driver,
        source=source,
        practice=None if include_practice else False,
    )
    return list(session.scalars(drive_query(f).order_by(Drive.id)))
