"""Many cars, each on a road drawn anew every episode from a pool: a Gymnasium `VectorEnv`.

A road is a (track, layout, layout_seed) triple. The pool holds one `SimCore` per road
(built on first use), each with a slot for every car; car i drives in the core of its
current road and is inactive in the others, so a car on a pooled road behaves exactly as
car i of a `BatchedDrivingEnv` on that road (one code path steps both). Each road has its
own reward function: the reward of a car is computed against its own road's reference.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode

from workers.sim.cars_vector import CarsVectorEnv, pick
from workers.sim.core import SimCore, StartState, StepResult
from workers.sim.observation import observe_serial, state_size
from workers.sim.reward import RewardFn
from workers.sim.sensor import RANGE_M
from workers.sim.start import start_from_options

ROAD_OPTION = "road"  # reset option: the pool index of each car's next road


@dataclass(frozen=True)
class Road:
    """One exact road: a track, an obstacle layout and the layout's seed (None: unseeded)."""

    track: str
    layout: str
    layout_seed: int | None = None

    @property
    def key(self) -> str:
        """A file-name-safe name, e.g. `gen314__gaussian__1003`."""
        seed = "none" if self.layout_seed is None else str(self.layout_seed)
        return f"{self.track}__{self.layout}__{seed}"


class PooledDrivingEnv(CarsVectorEnv):
    """`num_envs` cars, each on one of `roads` (see `DrivingEnv` for spaces and ends).

    A car's road is drawn when it is reset: `reset(options={"road": idx})` names it (an int
    or an array of shape (num_envs,)), otherwise it is drawn from that car's own generator
    with probabilities `weights` (default uniform), so a seeded reset is reproducible.
    `reward_fns[r]` is road r's reward (None: reward 0). The other reset options, the
    `reset_mask`, the autoreset modes, `sensor_range_m`, `lookahead_features` and
    `curvature_preview` are those of
    `BatchedDrivingEnv`.

    `infos["road"]` gives each car's pool index; `roads[infos["road"][i]]` its road.
    """

    def __init__(
        self,
        num_envs: int,
        roads: Sequence[Road],
        reward_fns: Sequence[RewardFn | None] | None = None,
        weights: Sequence[float] | None = None,
        max_rounds: int = 2,
        sensor: str = "analytic",
        autoreset_mode: str | AutoresetMode = "next_step",
        autoreset_options: dict[str, Any] | None = None,
        sensor_range_m: float = RANGE_M,
        lookahead_features: bool = False,
        curvature_preview: bool = False,
    ) -> None:
        if not roads:
            raise ValueError("the road pool is empty: give at least one road")
        self._setup(num_envs, autoreset_mode, autoreset_options, bool(lookahead_features),
                    bool(curvature_preview))  # fmt: skip
        self.roads = list(roads)
        n_roads = len(self.roads)
        self.reward_fns = list(reward_fns) if reward_fns is not None else [None] * n_roads
        if len(self.reward_fns) != n_roads:
            raise ValueError(f"{len(self.reward_fns)} reward functions for {n_roads} roads")
        w = np.ones(n_roads) if weights is None else np.asarray(weights, dtype=np.float64)
        if w.shape != (n_roads,) or np.any(w < 0) or w.sum() <= 0:
            raise ValueError(f"weights must be {n_roads} non-negative numbers, not all 0")
        self.weights = w / w.sum()
        self.max_rounds = max_rounds
        self.sensor = sensor
        self.sensor_range_m = sensor_range_m
        self.lookahead_features = bool(lookahead_features)
        self.curvature_preview = bool(curvature_preview)
        self.state_size = state_size(self.lookahead_features, self.curvature_preview)
        self._cores: list[SimCore | None] = [None] * n_roads
        self.core_of(0)  # fail early on a bad road or sensor name
        self.road = np.zeros(num_envs, dtype=np.int64)  # each car's pool index

    def core_of(self, r: int) -> SimCore:
        """Road r's simulation core (built on first use: a pool may be large)."""
        core = self._cores[r]
        if core is None:
            road = self.roads[r]
            core = SimCore(self.num_envs, road.track, road.layout, road.layout_seed,
                           self.reward_fns[r], self.max_rounds, self.sensor,
                           self.sensor_range_m, self.lookahead_features,
                           self.curvature_preview)  # fmt: skip
            # A road's core steps only the few cars on that road: starting the threaded
            # kernel costs more than it saves there (README "Speed": the pooled env).
            core._observe = observe_serial
            self._cores[r] = core
        return core

    def _reset_ids(self, ids: np.ndarray, options: dict[str, Any]) -> None:
        if len(ids) == 0:
            return
        options = dict(options)
        given = options.pop(ROAD_OPTION, None)
        roads = self.road.copy()
        starts: dict[int, StartState] = {}
        for i in ids:
            if given is None:
                # The road first, then the start, both from the car's own generator.
                roads[i] = int(self._rngs[i].choice(len(self.roads), p=self.weights))
            else:
                r = int(pick({ROAD_OPTION: given}, int(i), self.num_envs)[ROAD_OPTION])
                if not 0 <= r < len(self.roads):
                    raise ValueError(f"road {r} is not in the pool (0..{len(self.roads) - 1})")
                roads[i] = r
            core = self.core_of(int(roads[i]))
            starts[int(i)] = start_from_options(
                pick(options, int(i), self.num_envs), 1, self._rngs[i], core.track, core.clearance
            )
        # Every start is checked before any car moves: a bad one changes nothing.
        for i in ids:
            self.core_of(int(roads[i])).validate_start(starts[int(i)], np.array([i]))
        for i in ids:
            self.core_of(int(roads[i])).reset(np.array([i]), starts[int(i)], self._rngs[i])
        self.road[ids] = roads[ids]
        self._needs_reset[ids] = False

    def state(self) -> np.ndarray:
        out = np.empty((self.num_envs, self.state_size), dtype=np.float32)
        for r in np.unique(self.road):
            sel = self.road == r
            out[sel] = self.core_of(int(r)).state()[sel]
        return out

    def _step_cores(self, acts: np.ndarray, active: np.ndarray) -> StepResult:
        """Step each road's core with only its own active cars; merge the results by car."""
        n = self.num_envs
        reward = np.zeros(n)
        terminated = np.zeros(n, dtype=bool)
        truncated = np.zeros(n, dtype=bool)
        reason = np.full(n, "", dtype=object)
        terms: dict[str, np.ndarray] = {}
        for r in np.unique(self.road):
            sel = (self.road == r) & active
            if not sel.any():
                continue
            res = self.core_of(int(r)).step(acts, sel)
            reward[sel] = res.reward[sel]
            terminated[sel] = res.terminated[sel]
            truncated[sel] = res.truncated[sel]
            reason[sel] = res.end_reason[sel]
            for name, values in res.reward_terms.items():
                terms.setdefault(name, np.zeros(n))[sel] = np.asarray(values)[sel]
        return StepResult(reward, terminated, truncated, reason, terms)

    def _infos(self, result: StepResult | None) -> dict[str, Any]:
        merged: dict[str, Any] = {}
        for r in np.unique(self.road):
            sel = self.road == r
            arrays = self.core_of(int(r)).info_arrays(None)
            for key, value in arrays.items():
                if key not in merged:
                    merged[key] = np.empty_like(value)
                merged[key][sel] = value[sel]
        if result is not None:
            merged["end_reason"] = result.end_reason
            merged["reward_terms"] = result.reward_terms
        merged["road"] = self.road.copy()
        return merged
