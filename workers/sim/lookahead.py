"""Road information beyond the sensor: the curvature ahead and the next barricade past it.

The paper's agent sees 300 m (rays and the four barricade values); the expert it imitates
knew the whole road. These optional state values (`SimCore(lookahead_features=True)`) test
that field-of-view hypothesis (paper Fig 11): plain road data at stations past the sensor
range R, appended after the 310 values of `workers.sim.observation`.

| idx | name | range | scaled |
|---|---|---|---|
| 0-4 | curvature at R + 0, 75, 150, 225, 300 m ahead (+ bends left) | ±1/90 1/m | [-1, 1] |
| 5 | station distance from R to the next right-lane barricade beyond R | [0, 300] m | [0, 1] |
| 6 | the same for the left lane | [0, 300] m | [0, 1] |

Curvature is multiplied by 90 m (the sharpest bend of the named tracks, `gen314`, reads
±1) and clipped. A barricade value of 1 means none within 300 m past the range; one at
exactly R reads 0, where the in-range features (obs 7-8) read "none" (1).
"""

from __future__ import annotations

import numpy as np

from workers.sim.track import Track

LOOKAHEAD_OFFSETS_M = np.array([0.0, 75.0, 150.0, 225.0, 300.0])  # past the sensor range
LOOKAHEAD_BEYOND_M = 300.0  # how far past the range the barricade values look
CURVATURE_SCALE_M = 90.0  # curvature x this: the sharpest named bend (90 m radius) reads 1
LOOKAHEAD_SIZE = len(LOOKAHEAD_OFFSETS_M) + 2
LOOKAHEAD_NAMES: tuple[str, ...] = (
    *(f"curvature_ahead_{int(o)}m" for o in LOOKAHEAD_OFFSETS_M),
    "barricade_beyond_right",
    "barricade_beyond_left",
)
LOOKAHEAD_LOW = np.array([-1.0] * len(LOOKAHEAD_OFFSETS_M) + [0.0, 0.0], dtype=np.float32)
LOOKAHEAD_HIGH = np.ones(LOOKAHEAD_SIZE, dtype=np.float32)


def scaled_curvature(track: Track, stations_m: np.ndarray) -> np.ndarray:
    """The track's curvature at `stations_m` (any shape, wrapped) times CURVATURE_SCALE_M,
    clipped to ±1: the scale of every curvature value in the state."""
    return np.clip(track.curvature(stations_m) * CURVATURE_SCALE_M, -1.0, 1.0)


def lookahead_features(
    track: Track,
    obstacle_stations_m: np.ndarray,
    obstacle_positions_m: np.ndarray,
    stations_m: np.ndarray,
    range_m: float,
) -> np.ndarray:
    """(n, LOOKAHEAD_SIZE) values for cars at `stations_m` (in the lap) with a sensor range
    of `range_m`; obstacles as the layout's stations and track positions (D > 0: right)."""
    s = np.asarray(stations_m, dtype=np.float64)
    out = np.empty((len(s), LOOKAHEAD_SIZE))
    k = len(LOOKAHEAD_OFFSETS_M)
    where = s[:, None] + range_m + LOOKAHEAD_OFFSETS_M[None, :]
    out[:, :k] = scaled_curvature(track, where)
    ahead = (np.asarray(obstacle_stations_m)[None, :] - s[:, None]) % track.length_m
    beyond = ahead - range_m
    seen = (beyond >= 0.0) & (beyond <= LOOKAHEAD_BEYOND_M)
    right = np.asarray(obstacle_positions_m) > 0.0
    for col, in_lane in ((k, right), (k + 1, ~right)):
        dist = np.where(seen & in_lane[None, :], beyond, LOOKAHEAD_BEYOND_M)
        nearest = dist.min(axis=1) if dist.shape[1] else np.full(len(s), LOOKAHEAD_BEYOND_M)
        out[:, col] = nearest / LOOKAHEAD_BEYOND_M
    return out
