"""A tiny batched driving toy with the BatchedDrivingEnv API (autoreset disabled).

One straight lane "track" of LAP_M metres: steering moves the car sideways, torque changes
its speed. It ends like the real env (off road, too slow, rounds completed) and calls the
pluggable reward with a StepBatch-like record, so the learner and the paper's reward can be
tested without the simulator.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

OBS_DIM = 310
LAP_M = 100.0
DT_S = 0.1
LATERAL_M_PER_STEP = 0.6  # full steering moves the car this far sideways per step
ACCEL_KMH_PER_STEP = 4.0  # full torque changes the speed this much per step


@dataclass
class FakeStepBatch:
    station_m: np.ndarray
    station_in_lap_m: np.ndarray
    track_position_m: np.ndarray
    speed_kmh: np.ndarray
    steering: np.ndarray
    torque: np.ndarray
    prev_steering: np.ndarray
    prev_torque: np.ndarray
    terminated: np.ndarray


class FakeBatchedEnv:
    def __init__(self, num_envs: int, reward_fn: Any, max_rounds: int = 2) -> None:
        self.num_envs = num_envs
        self.reward_fn = reward_fn
        self.max_rounds = max_rounds
        self.rng = np.random.default_rng(0)
        n = num_envs
        self.s = np.zeros(n)
        self.s0 = np.zeros(n)
        self.D = np.zeros(n)
        self.V = np.full(n, 50.0)
        self.act = np.zeros((n, 2))
        self.prev_obs = np.zeros((n, 11), dtype=np.float32)

    def _cur_obs(self) -> np.ndarray:
        o = np.zeros((self.num_envs, 11), dtype=np.float32)
        o[:, 0], o[:, 1] = self.act[:, 0], self.act[:, 1]
        o[:, 2] = self.V / 100.0
        o[:, 4] = self.D / 6.0
        o[:, 5], o[:, 6] = (self.D - 3.0) / 6.0, (self.D + 3.0) / 6.0
        return o

    def _obs(self) -> np.ndarray:
        cur = self._cur_obs()
        out = np.zeros((self.num_envs, OBS_DIM), dtype=np.float32)
        out[:, :11], out[:, 11:22] = cur, self.prev_obs
        return out

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        options = options or {}
        mask = np.asarray(options.get("reset_mask", np.ones(self.num_envs, bool)), dtype=bool)
        station = np.asarray(options.get("station_m", np.zeros(self.num_envs)), dtype=float)
        d = np.asarray(options.get("track_position_m", np.full(self.num_envs, 3.0)), dtype=float)
        v = np.asarray(options.get("speed_kmh", np.full(self.num_envs, 50.0)), dtype=float)
        self.s[mask] = self.s0[mask] = station[mask]
        self.D[mask], self.V[mask] = d[mask], v[mask]
        self.act[mask] = 0.0
        self.prev_obs[mask] = self._cur_obs()[mask]
        self.reward_fn.reset(np.flatnonzero(mask), self.rng)
        return self._obs(), {}

    def step(self, actions: np.ndarray) -> tuple[Any, ...]:
        a = np.clip(np.asarray(actions, dtype=float), -1.0, 1.0)
        prev = self.act.copy()
        self.prev_obs = self._cur_obs()
        self.act = a
        self.D = self.D + LATERAL_M_PER_STEP * a[:, 0]
        self.V = np.clip(self.V + ACCEL_KMH_PER_STEP * a[:, 1], 0.0, 100.0)
        self.s = self.s + self.V / 3.6 * DT_S
        off_road = np.abs(self.D) > 6.0
        too_slow = self.V < 5.0
        terminated = off_road | too_slow
        rounds = np.floor((self.s - self.s0) / LAP_M).astype(int)
        truncated = ~terminated & (rounds >= self.max_rounds)
        batch = FakeStepBatch(
            station_m=self.s.copy(),
            station_in_lap_m=np.mod(self.s, LAP_M),
            track_position_m=self.D.copy(),
            speed_kmh=self.V.copy(),
            steering=a[:, 0].copy(),
            torque=a[:, 1].copy(),
            prev_steering=prev[:, 0],
            prev_torque=prev[:, 1],
            terminated=terminated,
        )
        reward, terms = self.reward_fn(batch)
        reason = np.full(self.num_envs, "", dtype=object)
        reason[truncated] = "rounds_completed"
        reason[too_slow] = "too_slow"
        reason[off_road] = "off_road"
        infos = {
            "s": self.s.copy(),
            "station_in_lap": np.mod(self.s, LAP_M),
            "steering": a[:, 0].copy(),
            "torque": a[:, 1].copy(),
            "x": self.s.copy(),
            "y": self.D.copy(),
            "heading": np.zeros(self.num_envs),
            "D": self.D.copy(),
            "V": self.V.copy(),
            "rounds_completed": rounds,
            "end_reason": reason,
            "reward_terms": terms,
        }
        return self._obs(), reward, terminated, truncated, infos


def toy_reference(d_m: float = 3.0, v_kmh: float = 50.0, k: int = 1) -> Any:
    """A flat human reference over the toy lap: D = d_m, V = v_kmh (k identical paths)."""
    from workers.rewards import ReferencePaths

    g = int(LAP_M)
    return ReferencePaths(1.0, np.full((k, g), d_m), np.full((k, g), v_kmh), LAP_M)
