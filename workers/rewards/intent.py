"""Intent features: where this lap's reference path lies against the mean path, just ahead.

The stochastic reward follows one of the expert's GP sample paths (one plausible round of
the expert). A policy that does not see which path it is asked to follow can only learn the
mean: its best answer to a random target is the target's expectation, and its rounds then
hardly differ (variance ratios near 0, README "Measures and the scorecard"). With these
features the policy reads the path's offset from the mean at a few stations ahead, so it
can drive the path, and rounds that follow different paths vary as the expert's do. At
evaluation a new path is drawn for every lap (`DrivingReward` with `path_per_lap`), as the
expert's rounds each take their own line.
"""

from __future__ import annotations

import numpy as np

from workers.rewards.reference import ReferencePaths

INTENT_OFFSETS_M: tuple[float, ...] = (0.0, 25.0, 50.0, 100.0, 200.0)  # ahead of the car
INTENT_D_SCALE_M = 2.0  # D offsets over this, clipped to [-1, 1]: a lane change saturates
INTENT_V_SCALE_KMH = 5.0  # V offsets over this, clipped to [-1, 1]
INTENT_NAMES: tuple[str, ...] = tuple(
    f"intent_{q}_+{offset:.0f}m" for q in ("D", "V") for offset in INTENT_OFFSETS_M
)
INTENT_SIZE = len(INTENT_NAMES)


def intent_features(
    paths: ReferencePaths,
    path_ids: np.ndarray,
    station_in_lap_m: np.ndarray,
    mean: ReferencePaths | None = None,
    spread: float = 1.0,
) -> np.ndarray:
    """(n, INTENT_SIZE) float32: spread · (path − mean) / scale of D at each offset, then
    of V.

    Car i follows `paths` row `path_ids[i]`; `mean` (default: `mean_path(paths)`) is the
    path the offsets are taken from; `spread` is the reward's `path_spread` (the share of
    the offset that the reward asks for)."""
    s = np.asarray(station_in_lap_m, dtype=np.float64)[:, None] + np.asarray(INTENT_OFFSETS_M)
    rows = np.asarray(path_ids, dtype=np.int64)[:, None]
    d_path, v_path = paths.at(rows, s)
    mean = mean_path(paths) if mean is None else mean
    d_mean, v_mean = mean.at(np.zeros_like(rows), s)
    d = np.clip(spread * (d_path - d_mean) / INTENT_D_SCALE_M, -1.0, 1.0)
    v = np.clip(spread * (v_path - v_mean) / INTENT_V_SCALE_KMH, -1.0, 1.0)
    return np.concatenate([d, v], axis=1).astype(np.float32)


def mean_path(paths: ReferencePaths) -> ReferencePaths:
    """The mean of the rows, as one path: the GP mean up to sampling noise, and the line
    that a policy blind to the path learns."""
    return ReferencePaths(
        paths.grid_step_m, paths.D.mean(axis=0), paths.V.mean(axis=0), paths.track_length_m
    )
