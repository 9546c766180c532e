"""Test drives for the study tests: kinematic runs along the centerline, stored as the
jobs store them (human drives; an evaluation with agent drives), fast and without torch.

Humans and the "agent" differ only in their speed profile: the motion is all there is.
"""

from __future__ import annotations

import functools

import numpy as np

from db.engine import Database
from db.models import Evaluation, Experiment, Run
from db.store import get_or_create_layout, save_drive
from workers.human.drive import SAMPLE_RATE_HZ, Drive
from workers.sim import get_track

TRACK, LAYOUT = "paper", "paper17"


@functools.cache
def _centerline() -> np.ndarray:
    track = get_track(TRACK)
    pts = track.sample(1.0, 0.0)
    return np.concatenate([pts[:, :3], np.arange(len(pts))[:, None] * 1.0], axis=1)


def kinematic_drive(
    driver: str, source: str, rnd: int, speed_kmh: float, wobble: float, seconds: float
) -> Drive:
    track = get_track(TRACK)
    n = int(seconds * SAMPLE_RATE_HZ)
    t = np.arange(n) / SAMPLE_RATE_HZ
    v = speed_kmh + wobble * np.sin(t * (0.3 + 0.05 * rnd))
    s = np.concatenate([[0.0], np.cumsum(v[1:] / 3.6 / SAMPLE_RATE_HZ)])
    d = 1.5 * np.sin(t * 0.2 + rnd)
    grid = _centerline()
    st = np.mod(s, track.length_m)
    cx = np.interp(st, grid[:, 3], grid[:, 0])
    cy = np.interp(st, grid[:, 3], grid[:, 1])
    hd = np.interp(st, grid[:, 3], np.unwrap(grid[:, 2]))
    # D is positive to the right of the heading.
    poses = np.stack([cx + d * np.sin(hd), cy - d * np.cos(hd), hd], axis=1)
    samples = {
        "t_s": t,
        "s_m": s,
        "lap": np.floor(s / track.length_m),
        "x_m": poses[:, 0],
        "y_m": poses[:, 1],
        "heading_rad": poses[:, 2],
        "D_m": d,
        "V_kmh": v,
        "steering": np.zeros(n),
        "torque": np.zeros(n),
    }
    return Drive(TRACK, LAYOUT, driver, source, rnd, samples)


def make_sources(
    db: Database, humans: int = 4, agent_rounds: int = 4, seconds: float = 240.0, tag: str = ""
) -> tuple[list[int], int]:
    """(human drive ids, evaluation id) on paper/paper17. Modules that share one database
    give each its own `tag` (the experiment and driver names carry it)."""
    suffix = f"-{tag}" if tag else ""
    length = get_track(TRACK).length_m
    with db.write() as s:
        human_ids = [
            save_drive(
                s,
                kinematic_drive(f"synth-{i}{suffix}", "synthetic", i + 1, 70.0, 8.0, seconds),
                length_m=length,
            ).id
            for i in range(humans)
        ]
        exp = Experiment(name=f"studies-test{suffix}")
        s.add(exp)
        s.flush()
        run = Run(experiment_id=exp.id, name="agent", status="succeeded")
        s.add(run)
        s.flush()
        lay = get_or_create_layout(s, TRACK, LAYOUT, None, length)
        ev = Evaluation(run_id=run.id, layout_id=lay.id, mode="deterministic", rounds=agent_rounds)
        s.add(ev)
        s.flush()
        for k in range(agent_rounds):
            rec = kinematic_drive(f"agent-run{run.id}", "agent", k + 1, 80.0, 3.0, seconds)
            save_drive(s, rec, length_m=length, run_id=run.id, evaluation_id=ev.id)
        return human_ids, ev.id
