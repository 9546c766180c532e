"""What a synthetic participant intends to do on a session: a lane plan and a speed plan.

Both are arrays on a 1 m grid of cumulative station over all rounds of the session,
drawn anew for each round from the participant's profile, so that rounds differ the way a
person's laps do: lane changes begin earlier or later, speeds vary a little.

By default the participant plans with the whole layout and road known (it brakes as early
as a curve or a tight manoeuvre anywhere ahead asks). `lookahead_m` limits that knowledge,
to test the paper's field-of-view hypothesis (Fig 11) from the expert's side: at station s
the participant knows the road's curvature up to s + lookahead_m and the barricades up to
there (and those passed), and nothing beyond. A lane change then starts at most
`lookahead_m` before its barricade (squeezed, and driven slower, if that is shorter than the
profile's), the decision to stay left for a right-lane barricade soon after needs that
barricade in sight at the return point, and every speed limit (curve, manoeuvre) reaches
back only to where it came into sight.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from workers.errors import UserError
from workers.human.profiles import Profile
from workers.sim.car import MAX_SPEED_KMH
from workers.sim.layouts import Layout
from workers.sim.track import RIGHT_LANE_CENTER_M, Track

GRID_STEP_M = 1.0
CURVE_PREVIEW_M = 80.0  # the stretch of road ahead whose sharpest curvature sets the speed
COMFORT_DECEL_MPS2 = 1.2  # slowing for a curve ahead starts early enough for this
MIN_CHANGE_GAP_M = 15.0  # a lane change ends at least this far before the barricade
MIN_SETTLE_M = 60.0  # shorter stays in the right lane than this are not worth returning for
MIN_CHANGE_TIME_S = 2.5  # a lane change squeezed into less road is driven slower
PASS_CLEARANCE_M = 9.0  # stay in the free lane this far past a barricade (half car + margin)
MIN_CHANGE_LENGTH_M = 25.0
MIN_LOOKAHEAD_M = 20.0  # a shorter sight of the road leaves no room to change lanes at all


@dataclass
class SessionPlan:
    stations_m: np.ndarray  # the grid, cumulative station
    track_position_m: np.ndarray  # aimed D (without the wander)
    speed_kmh: np.ndarray  # aimed speed
    lane_changes: list[tuple[float, float, float]]  # (start, end, target D)
    round_cruise_kmh: np.ndarray  # per round

    def at(self, s_m: float) -> tuple[float, float]:
        i = min(max(int(s_m / GRID_STEP_M), 0), len(self.stations_m) - 1)
        return float(self.track_position_m[i]), float(self.speed_kmh[i])


def _smooth_step(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * u)


def plan_session(
    track: Track,
    layout: Layout,
    profile: Profile,
    rounds: int,
    rng: np.random.Generator,
    lookahead_m: float | None = None,
) -> SessionPlan:
    """The session's lane and speed plan; `lookahead_m`: how far ahead the participant knows
    the road (None: all of it, the default; see the module docstring)."""
    if lookahead_m is not None and not (
        np.isfinite(lookahead_m) and lookahead_m >= MIN_LOOKAHEAD_M
    ):
        raise UserError(
            f"lookahead_m must be at least {MIN_LOOKAHEAD_M:.0f} m (or None: the whole "
            f"layout), got {lookahead_m}"
        )
    sight = np.inf if lookahead_m is None else float(lookahead_m)
    L = track.length_m
    total = rounds * L + 400.0  # past the finish line too, where the preview looks
    grid = np.arange(0.0, total, GRID_STEP_M)
    lap_of = np.minimum((grid // L).astype(int), rounds - 1)

    cruise = np.minimum(
        rng.normal(profile.cruise_kmh, profile.cruise_spread_kmh, rounds), MAX_SPEED_KMH - 1.0
    )
    lat_accel = profile.lateral_accel_mps2 * rng.uniform(0.92, 1.08, rounds)
    change_s = profile.change_duration_s * rng.uniform(0.85, 1.15, rounds)

    # Barricades of every lap, in cumulative stations; +1 right lane, -1 left lane.
    obstacles = [
        (o.station_m + lap * L, 1 if o.lane == "right" else -1, lap)
        for lap in range(rounds + 1)
        for o in layout.obstacles
    ]
    lane_changes: list[tuple[float, float, float]] = []
    causes: list[float] = []  # the barricade that each lane change is for (passed or ahead)
    lane, last_end = 1, 0.0
    # Station after which each lane is free of the barricades passed so far.
    free_from = {1: -np.inf, -1: -np.inf}

    def change(start: float, end: float, to: int, before: float, cause: float) -> None:
        nonlocal lane, last_end
        # Never enter a lane before its last barricade is behind the car; squeeze the
        # manoeuvre into what is left before the next barricade if needed.
        start = max(start, last_end + 5.0, free_from[to] + PASS_CLEARANCE_M)
        end = min(max(end, start + 20.0), before - PASS_CLEARANCE_M)
        end = max(end, start + MIN_CHANGE_LENGTH_M)
        lane_changes.append((start, end, to * RIGHT_LANE_CENTER_M))
        causes.append(cause)
        lane, last_end = to, end

    for k, (s_o, lane_o, lap) in enumerate(obstacles):
        lap = min(lap, rounds - 1)
        v_mps = cruise[lap] / 3.6
        dur_m = v_mps * change_s[lap]
        if lane_o == lane:
            ahead = float(np.clip(rng.normal(profile.change_ahead_m, profile.change_ahead_spread_m),
                                  dur_m / 2 + MIN_CHANGE_GAP_M, 260.0))  # fmt: skip
            # Nobody starts to avoid a barricade before it is in sight.
            ahead = min(ahead, sight)
            end = min(s_o - ahead + dur_m, s_o - MIN_CHANGE_GAP_M)
            change(max(end - dur_m, s_o - sight), end, -lane, s_o, s_o)
        free_from[lane_o] = s_o
        if lane == -1:
            back = s_o + profile.return_after_m * rng.uniform(0.7, 1.3)
            nxt = obstacles[k + 1] if k + 1 < len(obstacles) else None
            if nxt is not None and nxt[0] - back > sight:
                nxt = None  # not in sight where the return begins: the road looks free
            if nxt is not None and nxt[1] == 1 and nxt[0] - (back + dur_m) < MIN_SETTLE_M + dur_m:
                continue  # the right lane is blocked again soon: stay left
            before = nxt[0] if nxt is not None and nxt[1] == -1 else np.inf
            change(back, back + dur_m, 1, before, s_o)

    target_d = np.full(grid.shape, RIGHT_LANE_CENTER_M)
    current = RIGHT_LANE_CENTER_M
    for start, end, to in lane_changes:
        sel = grid >= start
        target_d[sel] = current + (to - current) * _smooth_step((grid[sel] - start) / (end - start))
        current = to
    target_d += profile.lane_bias_m
    if lookahead_m is not None:
        speed_kmh = _speed_in_sight(track, grid, cruise[lap_of], lat_accel[lap_of], profile,
                                    lane_changes, causes, sight)  # fmt: skip
        return SessionPlan(grid, target_d, speed_kmh, lane_changes, cruise)

    # Speed: the sharpest curve within the preview sets a limit, braking for it early.
    curv = np.abs(track.curvature(grid))
    window = int(CURVE_PREVIEW_M / GRID_STEP_M)
    padded = np.concatenate([curv, np.full(window, curv[-1])])
    ahead_curv = np.lib.stride_tricks.sliding_window_view(padded, window + 1).max(axis=1)[
        : len(grid)
    ]
    with np.errstate(divide="ignore"):
        v_curve = np.sqrt(lat_accel[lap_of] / ahead_curv) * 3.6
    speed = np.minimum(cruise[lap_of], v_curve)
    for start, end, _to in lane_changes:
        # Slow down a little around each manoeuvre, and enough to take a short one.
        mid, half = (start + end) / 2, (end - start) / 2 + 40.0
        bump = np.clip(1 - np.abs(grid - mid) / half, 0, 1)
        speed -= profile.obstacle_slowdown_kmh * _smooth_step(bump)
        inside = (grid >= start - 30.0) & (grid <= end + 10.0)
        speed[inside] = np.minimum(speed[inside], (end - start) / MIN_CHANGE_TIME_S * 3.6)
    v = speed / 3.6
    for i in range(len(v) - 2, -1, -1):
        v[i] = min(v[i], np.sqrt(v[i + 1] ** 2 + 2 * COMFORT_DECEL_MPS2 * GRID_STEP_M))
    return SessionPlan(grid, target_d, v * 3.6, lane_changes, cruise)


def _speed_in_sight(
    track: Track,
    grid: np.ndarray,
    cruise_kmh: np.ndarray,
    lat_accel_mps2: np.ndarray,
    profile: Profile,
    lane_changes: list[tuple[float, float, float]],
    causes: list[float],
    sight_m: float,
) -> np.ndarray:
    """The speed plan of a participant who knows the road only `sight_m` ahead (km/h).

    The same limits as the full-knowledge plan (cruise, the sharpest curve within the curve
    preview, a slowdown around each manoeuvre, a cap on short ones, braking at the comfort
    deceleration), but the speed at station i takes a limit at station i + k into account
    only if everything it comes from lies within i + sight_m: the curve preview is cut at
    the sight, and a manoeuvre counts once its barricade is in sight.
    """
    n = len(grid)
    window = int(CURVE_PREVIEW_M / GRID_STEP_M)
    curv = np.abs(track.curvature(grid))
    padded = np.concatenate([curv, np.full(window, curv[-1])])
    sharpest = np.lib.stride_tricks.sliding_window_view(padded, window + 1).max(axis=1)[:n]
    # Each grid point's manoeuvre terms, in the order plan_session applies them.
    spans = []
    for (start, end, _to), c in zip(lane_changes, causes, strict=True):
        mid, half = (start + end) / 2, (end - start) / 2 + 40.0
        lo = max(int(np.floor((mid - half) / GRID_STEP_M)), 0)
        hi = min(int(np.ceil((mid + half) / GRID_STEP_M)) + 1, n)
        if hi > lo:
            spans.append((start, end, mid, half, c, lo, hi))
    overlap = np.zeros(n + 1, dtype=np.int64)
    for *_, lo, hi in spans:
        overlap[lo] += 1
        overlap[hi] -= 1
    slots = max(1, int(np.cumsum(overlap).max()))
    count = np.zeros(n, dtype=np.int64)
    cause, bump, cap = np.zeros((n, slots)), np.zeros((n, slots)), np.zeros((n, slots))
    for start, end, mid, half, c, lo, hi in spans:
        idx, g = np.arange(lo, hi), grid[lo:hi]
        slot = count[lo:hi]
        cause[idx, slot] = c
        bump[idx, slot] = profile.obstacle_slowdown_kmh * _smooth_step(1 - np.abs(g - mid) / half)
        inside = (g >= start - 30.0) & (g <= end + 10.0)
        cap[idx, slot] = np.where(inside, (end - start) / MIN_CHANGE_TIME_S * 3.6, np.inf)
        count[lo:hi] += 1
    return _speed_kernel(
        grid, cruise_kmh, lat_accel_mps2, curv, sharpest, count, cause, bump, cap,
        int(sight_m / GRID_STEP_M), window, sight_m,
        2.0 * COMFORT_DECEL_MPS2 * GRID_STEP_M,
    )  # fmt: skip


@nb.njit(cache=True)
def _speed_kernel(
    grid, cruise_kmh, lat_accel, curv, sharpest, count, cause, bump, cap, horizon, window,
    sight_m, a2,
):  # fmt: skip
    n = grid.shape[0]
    out = np.empty(n)
    for i in range(n):
        best = np.inf
        known_until = grid[i] + sight_m
        cut = 0.0  # the sharpest curvature between j and the end of the sight
        for k in range(min(horizon, n - 1 - i), -1, -1):
            j = i + k
            if k >= horizon - window:
                cut = max(cut, curv[j])  # the preview reaches the end of the sight
                sharp = cut
            else:
                sharp = sharpest[j]
            val = cruise_kmh[j]
            if sharp > 0.0:
                val = min(val, np.sqrt(lat_accel[j] / sharp) * 3.6)
            for m in range(count[j]):
                if cause[j, m] <= known_until:
                    val = min(val - bump[j, m], cap[j, m])
            v = val / 3.6
            best = min(best, np.sqrt(v * v + a2 * k))
        out[i] = best * 3.6
    return out
