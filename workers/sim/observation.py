"""The 310-value state: current observation (11), previous observation (11), rays (288).

Observation order and scaling follow the paper's Table I:

| idx | name | range | scaled |
|---|---|---|---|
| 0 | steering ψ | ±25° | [-1, 1] |
| 1 | torque τ | [-1, 1] | [-1, 1] |
| 2 | speed V | [0, 100] km/h | [0, 1] |
| 3 | heading θ relative to the road | [-π, π] | [-1, 1] |
| 4 | track position D (right lane positive) | [-6, 6] m | [-1, 1] |
| 5 | Dr = D - 3 (to the right lane center) | [-9, 3] m | [-1, 1/3] |
| 6 | Dl = D + 3 (to the left lane center) | [-3, 9] m | [-1/3, 1] |
| 7-10 | nearest obstacle front-right, front-left, back-right, back-left | [0, 300] m | [0, 1] |

Rays (indices 22-309) are distances over 300 m in [0, 1], ray k at 1.25°·k counter-clockwise
from straight ahead; all read -1 while the car is off the road.

With the look-ahead option, 7 more values follow (indices 310-316, `workers.sim.lookahead`):
the curvature at five stations past the sensor range and the next barricade beyond it.
With the curvature preview, 6 more come last (`workers.sim.preview`): the curvature from
the car's station to 250 m ahead. `state_names` lists the order.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from workers.sim.car import MAX_SPEED_KMH
from workers.sim.lookahead import LOOKAHEAD_HIGH, LOOKAHEAD_LOW, LOOKAHEAD_NAMES, LOOKAHEAD_SIZE
from workers.sim.preview import PREVIEW_HIGH, PREVIEW_LOW, PREVIEW_NAMES, PREVIEW_SIZE
from workers.sim.sensor import NUM_RAYS, cast_rays
from workers.sim.track import HALF_ROAD_M, LANE_WIDTH_M, project_point

OBS_SIZE = 11
STATE_SIZE = 2 * OBS_SIZE + NUM_RAYS  # 310
OBS_NAMES: tuple[str, ...] = (
    "steering",
    "torque",
    "speed",
    "heading",
    "track_position",
    "right_lane_offset",
    "left_lane_offset",
    "obstacle_front_right",
    "obstacle_front_left",
    "obstacle_back_right",
    "obstacle_back_left",
)
LANE_OFFSET_SCALE_M = 9.0  # Dr, Dl span 12 m, scaled by their largest magnitude
OBS_LOW = np.array([-1, -1, 0, -1, -1, -1, -1 / 3, 0, 0, 0, 0], dtype=np.float32)
OBS_HIGH = np.array([1, 1, 1, 1, 1, 1 / 3, 1, 1, 1, 1, 1], dtype=np.float32)
STATE_LOW = np.concatenate([OBS_LOW, OBS_LOW, -np.ones(NUM_RAYS, np.float32)])
STATE_HIGH = np.concatenate([OBS_HIGH, OBS_HIGH, np.ones(NUM_RAYS, np.float32)])


def state_size(lookahead_features: bool = False, curvature_preview: bool = False) -> int:
    """Values in the state: 310, plus 7 with the look-ahead features, plus 6 with the
    curvature preview."""
    return (
        STATE_SIZE
        + (LOOKAHEAD_SIZE if lookahead_features else 0)
        + (PREVIEW_SIZE if curvature_preview else 0)
    )


def state_bounds(
    lookahead_features: bool = False, curvature_preview: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of every state value, for the observation space."""
    lows, highs = [STATE_LOW], [STATE_HIGH]
    if lookahead_features:
        lows.append(LOOKAHEAD_LOW)
        highs.append(LOOKAHEAD_HIGH)
    if curvature_preview:
        lows.append(PREVIEW_LOW)
        highs.append(PREVIEW_HIGH)
    return np.concatenate(lows), np.concatenate(highs)


def state_names(lookahead_features: bool = False, curvature_preview: bool = False) -> list[str]:
    """The name of every state value in order (previous observation `prev_*`, rays
    `ray_K`): what a policy's input columns mean, e.g. to widen one for new features."""
    names = [*OBS_NAMES, *(f"prev_{n}" for n in OBS_NAMES)]
    names += [f"ray_{k}" for k in range(NUM_RAYS)]
    if lookahead_features:
        names += LOOKAHEAD_NAMES
    if curvature_preview:
        names += PREVIEW_NAMES
    return names


@nb.njit(cache=True)
def _observe_one(
    n: int,
    table: np.ndarray,
    length_m: float,
    x: np.ndarray,
    y: np.ndarray,
    h: np.ndarray,
    v: np.ndarray,
    steer: np.ndarray,
    torque: np.ndarray,
    obs_stations: np.ndarray,
    obs_positions: np.ndarray,
    segments: np.ndarray,
    arcs: np.ndarray,
    cos_off: np.ndarray,
    sin_off: np.ndarray,
    range_m: float,
    station: np.ndarray,
    track_pos: np.ndarray,
    rel_heading: np.ndarray,
    obs: np.ndarray,
    rays: np.ndarray,
) -> None:
    s, d, road_h, _ = project_point(table, x[n], y[n])
    rel = (h[n] - road_h + np.pi) % (2.0 * np.pi) - np.pi
    station[n], track_pos[n], rel_heading[n] = s, d, rel
    front_r = front_l = back_r = back_l = range_m
    for j in range(obs_stations.shape[0]):
        ahead = (obs_stations[j] - s) % length_m
        behind = length_m - ahead
        if obs_positions[j] > 0.0:
            front_r = min(front_r, ahead)
            back_r = min(back_r, behind)
        else:
            front_l = min(front_l, ahead)
            back_l = min(back_l, behind)
    o = obs[n]
    o[0] = steer[n]
    o[1] = torque[n]
    o[2] = min(v[n] * 3.6 / MAX_SPEED_KMH, 1.0)
    o[3] = rel / np.pi
    o[4] = min(max(d / HALF_ROAD_M, -1.0), 1.0)
    half_lane = LANE_WIDTH_M / 2
    o[5] = min(max((d - half_lane) / LANE_OFFSET_SCALE_M, -1.0), 1.0 / 3.0)
    o[6] = min(max((d + half_lane) / LANE_OFFSET_SCALE_M, -1.0 / 3.0), 1.0)
    o[7] = front_r / range_m
    o[8] = front_l / range_m
    o[9] = back_r / range_m
    o[10] = back_l / range_m
    r = rays[n]
    if abs(d) > HALF_ROAD_M:
        for k in range(r.shape[0]):
            r[k] = -1.0
    else:
        cast_rays(x[n], y[n], h[n], segments, arcs, cos_off, sin_off, range_m, r)
        for k in range(r.shape[0]):
            r[k] /= range_m


@nb.njit(cache=True)
def observe_serial(
    table, length_m, x, y, h, v, steer, torque, obs_stations, obs_positions, segments, arcs,
    cos_off, sin_off, range_m, station, track_pos, rel_heading, obs, rays,
):  # fmt: skip
    for n in range(x.shape[0]):
        _observe_one(
            n, table, length_m, x, y, h, v, steer, torque, obs_stations, obs_positions,
            segments, arcs, cos_off, sin_off, range_m, station, track_pos, rel_heading, obs,
            rays,
        )  # fmt: skip


@nb.njit(cache=True, parallel=True)
def observe_parallel(
    table, length_m, x, y, h, v, steer, torque, obs_stations, obs_positions, segments, arcs,
    cos_off, sin_off, range_m, station, track_pos, rel_heading, obs, rays,
):  # fmt: skip
    for n in nb.prange(x.shape[0]):
        _observe_one(
            n, table, length_m, x, y, h, v, steer, torque, obs_stations, obs_positions,
            segments, arcs, cos_off, sin_off, range_m, station, track_pos, rel_heading, obs,
            rays,
        )  # fmt: skip


def set_observation_threads(n: int) -> int:
    """Threads of `observe_parallel` from now on (numba's, for this thread), at most the
    cores numba started with; returns the number set. One thread runs as fast as
    `observe_serial`: the loaded-machine setting (README: "Speed")."""
    if n < 1:
        raise ValueError("the observation kernel needs at least 1 thread")
    threads = min(int(n), nb.config.NUMBA_NUM_THREADS)
    nb.set_num_threads(threads)
    return threads
