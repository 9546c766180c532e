"""The paper's reward as a `RewardFn` for the simulator (workers/sim/reward.py protocol)."""

from __future__ import annotations

from typing import Any

import numpy as np

from workers.errors import UserError
from workers.rewards.config import RewardConfig
from workers.rewards.intent import intent_features, mean_path
from workers.rewards.reference import ReferencePaths
from workers.rewards.terms import TERMS, TermInputs

TERMINATION_TERM = "termination"


class DrivingReward:
    """Σ_k w_k · term_k at the agent's station, or the termination reward on terminal steps.

    Deterministic mode uses path 0 of `reference` (the GP means) for every car. Stochastic
    mode draws one of the K sample paths per car at each `reset` (a new episode), as the
    paper's eq. 2: the path stays fixed for the whole episode; with
    `config.path_per_lap` a new one is drawn each time a car starts a new lap (from the
    generator its reset was given). `config.path_spread` < 1 moves every path towards
    their mean: the car is asked for mean + spread · (path − mean).

    `intent(station_in_lap_m)` gives each car's path against the mean just ahead
    (`workers.rewards.intent`): what a policy with intent features is told.

    The returned named terms are already weighted and sum exactly to the total, so logging
    them shows where the reward comes from; "termination" is one of them.
    """

    def __init__(self, reference: ReferencePaths, config: RewardConfig | None = None) -> None:
        self.config = config or RewardConfig()
        self.reference = reference
        if self.config.mode == "deterministic" and reference.n_paths != 1:
            raise UserError(
                "the deterministic reward takes one reference path (the GP means); "
                "pass HumanReference.paths('deterministic')"
            )
        self._path_ids = np.zeros(0, dtype=np.int64)
        self._prev_error = np.zeros(0)  # |V_h - V_a| of each car's previous step, NaN: none
        self._lap = np.zeros(0, dtype=np.int64)  # each car's lap at its last step
        self._rngs: dict[int, np.random.Generator] = {}  # each car's, from its last reset
        self._mean = mean_path(reference)

    @property
    def path_ids(self) -> np.ndarray:
        """The reference path each car follows this episode."""
        return self._path_ids

    def _ensure_size(self, n: int) -> None:
        if self._path_ids.size < n:
            grown = np.zeros(n, dtype=np.int64)
            grown[: self._path_ids.size] = self._path_ids
            self._path_ids = grown
            prev = np.full(n, np.nan)
            prev[: self._prev_error.size] = self._prev_error
            self._prev_error = prev
            lap = np.zeros(n, dtype=np.int64)
            lap[: self._lap.size] = self._lap
            self._lap = lap

    def reset(self, env_ids: np.ndarray, rng: np.random.Generator) -> None:
        ids = np.atleast_1d(np.asarray(env_ids, dtype=np.int64))
        if ids.size == 0:
            return
        self._ensure_size(int(ids.max()) + 1)
        self._prev_error[ids] = np.nan  # a new episode has no previous step
        self._lap[ids] = 0  # a car starts inside its first lap (station < track length)
        for i in ids:
            self._rngs[int(i)] = rng
        if self.config.mode == "stochastic":
            self._path_ids[ids] = rng.integers(0, self.reference.n_paths, size=ids.size)
        else:
            self._path_ids[ids] = 0

    def __call__(self, batch: Any) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        n = np.shape(batch.station_m)[0]
        self._ensure_size(n)
        if self.config.mode == "stochastic" and self.config.path_per_lap:
            self._new_laps(np.asarray(batch.station_m, dtype=np.float64))
        # The lap-periodic grid makes the cumulative station and the station in lap agree.
        d_h, v_h = self._targets(self._path_ids[:n], batch.station_in_lap_m)
        inputs = TermInputs(
            speed_kmh=np.asarray(batch.speed_kmh, dtype=np.float64),
            track_position_m=np.asarray(batch.track_position_m, dtype=np.float64),
            steering=np.asarray(batch.steering, dtype=np.float64),
            torque=np.asarray(batch.torque, dtype=np.float64),
            prev_steering=np.asarray(batch.prev_steering, dtype=np.float64),
            prev_torque=np.asarray(batch.prev_torque, dtype=np.float64),
            ref_speed_kmh=v_h,
            ref_track_position_m=d_h,
            prev_speed_error_kmh=self._prev_error[:n].copy(),
            ref_track_position_std_m=self._d_std(batch.station_in_lap_m),
        )
        self._prev_error[:n] = np.abs(v_h - inputs.speed_kmh)
        terminated = np.asarray(batch.terminated, dtype=bool)
        keep = ~terminated if self.config.termination_replaces else np.ones(n, dtype=bool)
        terms: dict[str, np.ndarray] = {}
        for name, weight in self.config.weights.items():
            terms[name] = np.where(keep, weight * TERMS[name](inputs), 0.0)
        terms[TERMINATION_TERM] = np.where(terminated, self.config.termination_reward, 0.0)
        total = np.sum(np.stack(list(terms.values())), axis=0)
        return total, terms

    def _d_std(self, station_m: Any) -> np.ndarray | None:
        if "track_position_in_band" not in self.config.weights:
            return None  # the only term that reads it; the paths may carry no σ
        return self.reference.D_std_at(np.asarray(station_m, dtype=np.float64))

    def _targets(self, path_ids: np.ndarray, station_m: Any) -> tuple[np.ndarray, np.ndarray]:
        d_h, v_h = self.reference.at(path_ids, station_m)
        spread = float(self.config.path_spread)
        if spread == 1.0 or self.config.mode != "stochastic":
            return d_h, v_h
        d_m, v_m = self._mean.at(np.zeros_like(path_ids), station_m)
        return d_m + spread * (d_h - d_m), v_m + spread * (v_h - v_m)

    def _new_laps(self, station_m: np.ndarray) -> None:
        length = float(self.reference.track_length_m)  # type: ignore[arg-type]
        lap = np.floor(station_m / length).astype(np.int64)
        for i in np.flatnonzero(lap != self._lap[: lap.size]):
            rng = self._rngs.get(int(i))
            if rng is not None:
                self._path_ids[i] = rng.integers(0, self.reference.n_paths)
        self._lap[: lap.size] = lap

    def intent(self, station_in_lap_m: np.ndarray) -> np.ndarray:
        """(n, INTENT_SIZE) float32: each car's reference path against the mean path at
        the intent offsets ahead of `station_in_lap_m` (n,); zeros in deterministic mode."""
        n = np.shape(station_in_lap_m)[0]
        self._ensure_size(n)
        return intent_features(self.reference, self._path_ids[:n], station_in_lap_m, self._mean,
                               float(self.config.path_spread))  # fmt: skip
