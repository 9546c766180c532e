"""A cheap lane-keeping rule for simulator tests (not the synthetic human driver)."""

from __future__ import annotations

import numpy as np

from workers.sim.car import MAX_STEER_RAD, UNDERSTEER_S2_PER_M2, WHEELBASE_M


def keep_lane(
    info: dict, target_d: float = 3.0, torque: float = 0.2, curvature: float = 0.0
) -> np.ndarray:
    """Steer toward a track position with curvature feed-forward; constant torque."""
    v = np.asarray(info["V"]) / 3.6
    feed = np.arctan(WHEELBASE_M * curvature) * (1 + UNDERSTEER_S2_PER_M2 * v**2) / MAX_STEER_RAD
    steer = feed + 0.15 * (np.asarray(info["D"]) - target_d) - 2.5 * np.asarray(info["rel_heading"])
    steer = np.clip(steer, -1.0, 1.0)
    return np.stack([steer, np.full_like(steer, torque)], axis=-1)
