"""The scripted baseline: a lane keeper that does NOT imitate anyone.

It is a reference driver for the scorecard (`workers/pipeline/scorecard.py`), the floor an
imitating agent must beat: it keeps the right lane, starts a lane change a fixed distance
before every barricade in its lane, returns right a fixed distance after passing, and picks
its speed by one rule from the curvature ahead (a fixed lateral acceleration, capped at a
cruise speed). No reaction delay, no noise, no wander, no data of any driver: every round
is the same up to the start state, so its lap-to-lap variance is near zero.

Its drives are recorded like the synthetic participants' (source "synthetic", driver
"baseline", meta {"controller": "baseline"}): they are synthetic data.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workers.human.drive import COLUMNS, Drive, sample_row
from workers.sim import DrivingEnv, get_layout, get_track
from workers.sim.car import (
    ACCEL_MAX_MPS2,
    DRAG_PER_M,
    MAX_STEER_RAD,
    ROLLING_MPS2,
    UNDERSTEER_S2_PER_M2,
    WHEELBASE_M,
)
from workers.sim.layouts import Layout
from workers.sim.track import LEFT_LANE_CENTER_M, RIGHT_LANE_CENTER_M, Track

BASELINE_DRIVER = "baseline"


@dataclass(frozen=True)
class BaselineParams:
    change_distance_m: float = 100.0  # lane change starts this far before a barricade
    return_after_m: float = 25.0  # back to the right lane this far past it
    change_length_m: float = 70.0  # the lane-change ramp of the aim point
    cruise_kmh: float = 92.0  # free-road speed
    lateral_accel_mps2: float = 2.6  # curve speed: v = sqrt(a / |κ|) over the preview
    curve_preview_m: float = 80.0
    preview_s: float = 1.2  # steering preview (pure pursuit)
    speed_gain_per_kmh: float = 0.06


class LaneKeeperBaseline:
    """Commands (steering, torque) from the env's info dict (s, D, rel_heading, V)."""

    def __init__(self, track: Track, layout: Layout, params: BaselineParams | None = None):
        self.track = track
        self.layout = layout
        self.p = params or BaselineParams()
        # Both rules depend on the station only: tabulate them once on a 1 m lap grid.
        self.grid_m = np.arange(0.0, track.length_m, 1.0)
        self.aim_d_m = self._tabulate_track_position(self.grid_m)
        self.aim_v_kmh = self._tabulate_speed(self.grid_m)

    def _tabulate_track_position(self, s: np.ndarray) -> np.ndarray:
        """Right lane; left from change_distance before to return_after past each right-lane
        barricade, ramped linearly over change_length_m (a left barricade needs nothing)."""
        length = self.track.length_m
        p = self.p
        left = np.zeros(s.size)
        for o in self.layout.obstacles:
            if o.lane != "right":
                continue
            for shift in (-length, 0.0, length):
                start = o.station_m + shift - p.change_distance_m
                end = o.station_m + shift + p.return_after_m
                up = np.clip((s - (start - p.change_length_m)) / p.change_length_m, 0.0, 1.0)
                down = np.clip(1.0 - (s - end) / p.change_length_m, 0.0, 1.0)
                left = np.maximum(left, np.minimum(up, down))
        return RIGHT_LANE_CENTER_M + left * (LEFT_LANE_CENTER_M - RIGHT_LANE_CENTER_M)

    def _tabulate_speed(self, s: np.ndarray) -> np.ndarray:
        length = self.track.length_m
        ahead = np.arange(0.0, self.p.curve_preview_m + 1.0, 5.0)
        curv = np.abs(self.track.curvature(np.mod(s[:, None] + ahead[None, :], length)))
        worst = np.max(curv, axis=1)
        with np.errstate(divide="ignore"):
            v_curve = np.sqrt(self.p.lateral_accel_mps2 / worst) * 3.6
        return np.minimum(self.p.cruise_kmh, v_curve)

    def _lookup(self, table: np.ndarray, s_m: float) -> float:
        x = s_m % self.track.length_m
        i = min(int(x), table.size - 1)
        frac = x - i
        return float((1.0 - frac) * table[i] + frac * table[(i + 1) % table.size])

    def aim_track_position(self, s_m: float) -> float:
        return self._lookup(self.aim_d_m, s_m)

    def aim_speed_kmh(self, s_m: float) -> float:
        return self._lookup(self.aim_v_kmh, s_m)

    def act(self, info: dict) -> np.ndarray:
        s, d, rel, v_kmh = info["s"], info["D"], info["rel_heading"], info["V"]
        v = max(v_kmh / 3.6, 1.0)
        preview = max(8.0, v * self.p.preview_s)
        aim = self.aim_track_position(s + preview)
        # Heading left of the road (rel > 0) moves toward negative D.
        error = aim - (d - preview * np.sin(rel))
        curvature = float(self.track.curvature(s + 0.5 * preview)) - 2.0 * error / preview**2
        wheel = np.arctan(WHEELBASE_M * curvature) * (1.0 + UNDERSTEER_S2_PER_M2 * v * v)
        steer = float(np.clip(wheel / MAX_STEER_RAD, -1.0, 1.0))
        hold = (DRAG_PER_M * v * v + ROLLING_MPS2) / ACCEL_MAX_MPS2
        target = self.aim_speed_kmh(s + v)
        torque = float(np.clip(hold + self.p.speed_gain_per_kmh * (target - v_kmh), -1.0, 1.0))
        return np.array([steer, torque])


def drive_baseline(
    track: str = "paper",
    layout: str = "paper17",
    layout_seed: int | None = None,
    rounds: int = 7,
    params: BaselineParams | None = None,
    start_speed_kmh: float = 70.0,
) -> list[Drive]:
    """`rounds` rounds from the start line in one go, split into drives at the line."""
    t = get_track(track)
    lay = get_layout(layout, t, layout_seed)
    ctl = LaneKeeperBaseline(t, lay, params)
    env = DrivingEnv(t, lay, max_rounds=rounds)
    _, info = env.reset(
        seed=0,
        options={"station_m": 0.0, "track_position_m": RIGHT_LANE_CENTER_M,
                 "speed_kmh": start_speed_kmh},
    )  # fmt: skip
    rows = [sample_row(info, 0)]
    step, end_reason = 0, ""
    while True:
        _, _, term, trunc, info = env.step(ctl.act(info))
        step += 1
        rows.append(sample_row(info, step))
        if term or trunc:
            end_reason = str(info["end_reason"])
            break
    data = np.array(rows)
    lap_col = COLUMNS.index("lap")
    drives = []
    for r in range(rounds):
        sel = data[:, lap_col] == r
        if not sel.any():
            break
        samples = {c: data[sel, i].copy() for i, c in enumerate(COLUMNS)}
        samples["t_s"] -= samples["t_s"][0]
        meta = {"controller": "baseline"}
        if r == int(data[-1, lap_col]) and end_reason != "rounds_completed":
            meta["end_reason"] = end_reason
        drives.append(
            Drive(track=track, layout=layout, layout_seed=lay.seed, driver=BASELINE_DRIVER,
                  source="synthetic", round=r + 1, samples=samples, meta=meta)
        )  # fmt: skip
    return drives


__all__ = ["BASELINE_DRIVER", "BaselineParams", "LaneKeeperBaseline", "drive_baseline"]
