"""Synthetic D(s), V(s) rounds that look like one driver's laps, for the GP tests.

Arrays with known structure, made without the simulator (the GP tests stay fast and
independent of `workers.human`, which drives synthetic participants in the simulator):
lane keeping at
D ≈ +3 m, lane changes to D ≈ -3 m around right-lane obstacles with round-to-round timing
jitter, speed from a curvature-like profile (60-100 km/h), 10 Hz sampling. Data made here is
always synthetic; callers label it so.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PAPER_TRACK_LENGTH_M = 4700.0
OBSTACLES_PER_PAPER_TRACK = 17
SAMPLE_RATE_HZ = 10.0
RIGHT_LANE_D_M = 3.0
LEFT_LANE_D_M = -3.0
SPEED_CAP_KMH = 100.0
PROFILE_STEP_M = 1.0  # resolution of the per-round D(s), V(s) profiles before sampling


@dataclass(frozen=True)
class SyntheticRounds:
    """Samples of several rounds, concatenated; `round_ids` tells them apart."""

    track_length_m: float
    s_m: np.ndarray  # station within the lap, [0, track_length_m)
    D_m: np.ndarray
    V_kmh: np.ndarray
    round_ids: np.ndarray
    obstacle_s_m: np.ndarray
    obstacle_right_lane: np.ndarray

    def stretch(self, start_m: float, end_m: float) -> SyntheticRounds:
        """The samples with start_m <= s < end_m (an open segment, not periodic)."""
        keep = (self.s_m >= start_m) & (self.s_m < end_m)
        return SyntheticRounds(
            track_length_m=end_m - start_m,
            s_m=self.s_m[keep] - start_m,
            D_m=self.D_m[keep],
            V_kmh=self.V_kmh[keep],
            round_ids=self.round_ids[keep],
            obstacle_s_m=self.obstacle_s_m,
            obstacle_right_lane=self.obstacle_right_lane,
        )


def _smooth_periodic(x: np.ndarray, sigma_steps: float) -> np.ndarray:
    """Gaussian smoothing of a periodic series through the FFT (seam-free by construction)."""
    n = x.size
    freq = np.fft.rfftfreq(n)
    gain = np.exp(-2.0 * (np.pi * freq * sigma_steps) ** 2)
    return np.fft.irfft(np.fft.rfft(x) * gain, n)


def _smooth_noise(rng: np.random.Generator, n: int, corr_steps: float, std: float) -> np.ndarray:
    """Periodic correlated noise with a given standard deviation."""
    raw = _smooth_periodic(rng.standard_normal(n), corr_steps)
    return raw * (std / max(float(raw.std()), 1e-12))


def _ramp(x: np.ndarray) -> np.ndarray:
    """Smooth 0 → 1 step over x in [0, 1] (a cosine ramp, like a steering manoeuvre)."""
    t = np.clip(x, 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * t)


def speed_profile_kmh(track_length_m: float, rng: np.random.Generator) -> np.ndarray:
    """Target speed on a 1 m grid: fast straights, slow curves, smooth transitions."""
    n = round(track_length_m / PROFILE_STEP_M)
    target = np.empty(n)
    pos = 0
    straight = True
    while pos < n:
        if straight:
            length, speed = rng.uniform(250, 550), rng.uniform(92, 99)
        else:
            length, speed = rng.uniform(150, 350), rng.uniform(60, 78)
        end = min(n, pos + round(length / PROFILE_STEP_M))
        target[pos:end] = speed
        pos = end
        straight = not straight
    return _smooth_periodic(target, 40.0 / PROFILE_STEP_M)


def synthetic_rounds(
    track_length_m: float = PAPER_TRACK_LENGTH_M,
    n_rounds: int = 8,
    seed: int = 0,
    timing_jitter_m: float = 6.0,
    lateral_noise_m: float = 0.2,
    speed_noise_kmh: float = 1.5,
) -> SyntheticRounds:
    """Rounds of one synthetic driver on a closed track (obstacle density of the paper track)."""
    rng = np.random.default_rng(seed)
    n = round(track_length_m / PROFILE_STEP_M)
    grid = np.arange(n) * PROFILE_STEP_M
    n_obs = max(1, round(OBSTACLES_PER_PAPER_TRACK * track_length_m / PAPER_TRACK_LENGTH_M))
    spacing_m = track_length_m / n_obs
    obstacle_s = (np.arange(n_obs) + 0.5) * spacing_m + rng.uniform(-0.15, 0.15, n_obs) * spacing_m
    # 9 of the paper's 17 obstacles block the right lane, where this driver keeps.
    right = rng.permutation(np.arange(n_obs) < round(n_obs * 9 / 17))
    v_target = speed_profile_kmh(track_length_m, rng)

    s_all, d_all, v_all, r_all = [], [], [], []
    for round_id in range(1, n_rounds + 1):
        # D: right lane; each right-lane obstacle is passed in the left lane.
        lane_change = np.zeros(n)
        slowdown = np.zeros(n)
        for s_obs in obstacle_s[right]:
            start = s_obs - 75.0 + rng.normal(0.0, timing_jitter_m)
            back = s_obs + 20.0 + rng.normal(0.0, timing_jitter_m)
            length_out = rng.uniform(32.0, 42.0)
            length_back = rng.uniform(35.0, 50.0)
            # Distance along the circle so obstacles near the seam work too.
            rel = (grid - start + track_length_m / 2) % track_length_m - track_length_m / 2
            out = _ramp(rel / length_out)
            ret = _ramp((rel - (back - start)) / length_back)
            lane_change = np.maximum(lane_change, out - ret)
            slowdown = np.maximum(slowdown, np.exp(-0.5 * ((rel - 40.0) / 40.0) ** 2))
        d = RIGHT_LANE_D_M + (LEFT_LANE_D_M - RIGHT_LANE_D_M) * lane_change
        d = d + _smooth_noise(rng, n, 25.0 / PROFILE_STEP_M, lateral_noise_m)
        d = d + rng.normal(0.0, 0.03, n)
        v = (
            v_target
            + rng.normal(0.0, 2.0)
            + _smooth_noise(rng, n, 80.0 / PROFILE_STEP_M, speed_noise_kmh)
            - 4.0 * slowdown
            + rng.normal(0.0, 0.1, n)
        )
        v = np.minimum(v, SPEED_CAP_KMH)

        # 10 Hz sampling: integrate the station with the speed of the profile.
        s = [rng.uniform(0.0, 2.0)]
        dt_s = 1.0 / SAMPLE_RATE_HZ
        while True:
            v_here = np.interp(s[-1], grid, v, period=track_length_m)
            nxt = s[-1] + v_here / 3.6 * dt_s
            if nxt >= track_length_m:
                break
            s.append(nxt)
        s_arr = np.asarray(s)
        s_all.append(s_arr)
        d_all.append(np.interp(s_arr, grid, d, period=track_length_m))
        v_all.append(np.interp(s_arr, grid, v, period=track_length_m))
        r_all.append(np.full(s_arr.size, round_id))
    return SyntheticRounds(
        track_length_m=track_length_m,
        s_m=np.concatenate(s_all),
        D_m=np.concatenate(d_all),
        V_kmh=np.concatenate(v_all),
        round_ids=np.concatenate(r_all),
        obstacle_s_m=obstacle_s,
        obstacle_right_lane=right,
    )


def tile(rounds: SyntheticRounds, copies: int) -> SyntheticRounds:
    """The same rounds on a track `copies` times longer (for the linear-scaling benchmark)."""
    length = rounds.track_length_m
    offsets = [k * length for k in range(copies)]
    return SyntheticRounds(
        track_length_m=length * copies,
        s_m=np.concatenate([rounds.s_m + o for o in offsets]),
        D_m=np.tile(rounds.D_m, copies),
        V_kmh=np.tile(rounds.V_kmh, copies),
        round_ids=np.tile(rounds.round_ids, copies),
        obstacle_s_m=np.concatenate([rounds.obstacle_s_m + o for o in offsets]),
        obstacle_right_lane=np.tile(rounds.obstacle_right_lane, copies),
    )
