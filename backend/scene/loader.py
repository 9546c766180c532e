"""What a selection (a drive, a run, an evaluation, a GP fit) puts in the 3D view, read from
the database: the place, the drives to draw and replay, and the human's 99 % band.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from sqlalchemy import select

from db.engine import Database
from db.models import Drive, Driver, Evaluation, GPFit, Layout, Track
from db.store import load_drive
from workers.human.drive import Drive as DriveRecord

MAX_HUMAN_DRIVES = 4  # drawn beside an agent: enough to see the spread, few enough to read
MAX_AGENT_DRIVES = 7
BAND_STEP_M = 2.0


@dataclass
class Band:
    """The human's 99 % band of D and V on a station grid."""

    stations_m: np.ndarray
    d_lower_m: np.ndarray
    d_upper_m: np.ndarray
    v_lower_kmh: np.ndarray | None
    v_upper_kmh: np.ndarray | None
    name: str

    def at(self, station_in_lap_m: float) -> dict[str, float]:
        s = float(station_in_lap_m)
        out = {
            "D_lo": float(np.interp(s, self.stations_m, self.d_lower_m)),
            "D_hi": float(np.interp(s, self.stations_m, self.d_upper_m)),
        }
        if self.v_lower_kmh is not None and self.v_upper_kmh is not None:
            out["V_lo"] = float(np.interp(s, self.stations_m, self.v_lower_kmh))
            out["V_hi"] = float(np.interp(s, self.stations_m, self.v_upper_kmh))
        return out


@dataclass
class SceneData:
    title: str
    track: str
    layout: str
    layout_seed: int | None
    drives: list[tuple[str, str, DriveRecord]] = field(default_factory=list)  # (label, group, rec)
    band: Band | None = None


def band_of(fit: GPFit, track_length_m: float) -> Band:
    """The fit's own 99 % band (`ArcLengthGP.band`) on a 2 m grid."""
    from workers.gp.estimator import ArcLengthGP

    d = ArcLengthGP.from_bytes(fit.d_model)
    grid = np.asarray(d.grid_s_m_)
    s = np.arange(0.0, min(track_length_m, float(grid[-1]) + 1e-9), BAND_STEP_M)
    d_lo, d_hi = (np.interp(s, grid, e) for e in d.band())
    v_lo = v_hi = None
    if fit.v_model:
        v = ArcLengthGP.from_bytes(fit.v_model)
        v_lo, v_hi = (np.interp(s, np.asarray(v.grid_s_m_), e) for e in v.band())
    return Band(s, d_lo, d_hi, v_lo, v_hi, fit.name)


def _place(session, layout_id: int) -> tuple[str, str, int]:
    lay = session.get(Layout, layout_id)
    track = session.get(Track, lay.track_id)
    return track.name, lay.name, lay.seed


def _label(session, row: Drive) -> str:
    driver = session.get(Driver, row.driver_id)
    practice = " practice" if row.practice else ""
    return f"{driver.name} · round {row.round}{practice} · {row.source} #{row.id}"


def _human_fit(session, layout_id: int) -> GPFit | None:
    return session.scalar(
        select(GPFit)
        .where(GPFit.layout_id == layout_id, GPFit.source != "agent")
        .order_by(GPFit.id.desc())
        .limit(1)
    )


def _with_band(session, data: SceneData, fit: GPFit | None) -> SceneData:
    if fit is not None:
        data.band = band_of(fit, fit.track_length_m)
    return data


def load(db: Database, kind: str, obj_id: int) -> SceneData:
    """Raises LookupError when the selection does not exist (or has nothing to show)."""
    with db.read() as s:
        if kind == "run":
            ev = s.scalar(
                select(Evaluation)
                .where(Evaluation.run_id == obj_id)
                .order_by(Evaluation.id.desc())
                .limit(1)
            )
            if ev is None:
                raise LookupError(f"run {obj_id} has no evaluation yet")
            kind, obj_id = "evaluation", ev.id
        if kind == "drive":
            row = s.get(Drive, obj_id)
            if row is None:
                raise LookupError(f"drive {obj_id} not found")
            track, layout, seed = _place(s, row.layout_id)
            data = SceneData(_label(s, row), track, layout, seed)
            data.drives.append((_label(s, row), _group(row), load_drive(s, row)))
            return _with_band(s, data, _human_fit(s, row.layout_id))
        if kind == "evaluation":
            ev = s.get(Evaluation, obj_id)
            if ev is None:
                raise LookupError(f"evaluation {obj_id} not found")
            agent = list(
                s.scalars(
                    select(Drive)
                    .where(Drive.evaluation_id == ev.id)
                    .order_by(Drive.id)
                    .limit(MAX_AGENT_DRIVES)
                )
            )
            fit = s.get(GPFit, ev.human_gp_fit_id) if ev.human_gp_fit_id else None
            layout_id = ev.layout_id or (agent[0].layout_id if agent else None)
            if layout_id is None:
                raise LookupError(f"evaluation {obj_id} has no drives yet")
            if fit is None:
                fit = _human_fit(s, layout_id)
            track, layout, seed = _place(s, layout_id)
            data = SceneData(f"evaluation {ev.id} of run {ev.run_id}", track, layout, seed)
            for row in _human_rows(s, fit, layout_id):
                data.drives.append((_label(s, row), "human", load_drive(s, row)))
            for row in agent:
                data.drives.append((_label(s, row), "agent", load_drive(s, row)))
            return _with_band(s, data, fit)
        if kind == "gp_fit":
            fit = s.get(GPFit, obj_id)
            if fit is None:
                raise LookupError(f"GP fit {obj_id} not found")
            track, layout, seed = _place(s, fit.layout_id)
            data = SceneData(fit.name, track, layout, seed)
            for row in _human_rows(s, fit, fit.layout_id):
                data.drives.append((_label(s, row), _group(row), load_drive(s, row)))
            return _with_band(s, data, fit)
    raise LookupError(f"unknown kind {kind!r}")


def _group(row: Drive) -> str:
    return "agent" if row.source == "agent" else "human"


def _human_rows(session, fit: GPFit | None, layout_id: int) -> list[Drive]:
    ids = list((fit.drive_ids if fit is not None else None) or [])[:MAX_HUMAN_DRIVES]
    if ids:
        return list(session.scalars(select(Drive).where(Drive.id.in_(ids)).order_by(Drive.id)))
    return list(
        session.scalars(
            select(Drive)
            .where(
                Drive.layout_id == layout_id,
                Drive.source != "agent",
                Drive.practice.is_(False),
            )
            .order_by(Drive.id)
            .limit(MAX_HUMAN_DRIVES)
        )
    )
