"""What every vector env of cars shares: the autoreset modes, the spaces, reset and step.

`BatchedDrivingEnv` (all cars on one road) and `PooledDrivingEnv` (each car on a road of a
pool) differ only in how the cars are reset, stepped, observed and described; those four
are theirs (`_reset_ids`, `_step_cores`, `state`, `_infos`), the rest is here once.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from workers.sim.core import StepResult
from workers.sim.env import check_actions
from workers.sim.observation import state_bounds

_MODES = {m.value: m for m in AutoresetMode} | {
    "next_step": AutoresetMode.NEXT_STEP,
    "same_step": AutoresetMode.SAME_STEP,
    "disabled": AutoresetMode.DISABLED,
}


class CarsVectorEnv(VectorEnv):
    """The Gymnasium vector protocol for `num_envs` cars; subclasses say how they drive."""

    def _setup(
        self,
        num_envs: int,
        autoreset_mode: str | AutoresetMode,
        autoreset_options: dict[str, Any] | None,
        lookahead_features: bool,
        curvature_preview: bool,
    ) -> None:
        key = autoreset_mode.value if isinstance(autoreset_mode, AutoresetMode) else autoreset_mode
        if key not in _MODES:
            raise ValueError(
                f"unknown autoreset_mode {autoreset_mode!r}; "
                "choose 'next_step', 'same_step' or 'disabled'"
            )
        self.autoreset_mode = _MODES[key]
        self.metadata = {"autoreset_mode": self.autoreset_mode}
        self.num_envs = num_envs
        low, high = state_bounds(lookahead_features, curvature_preview)
        self.single_observation_space = gym.spaces.Box(low, high, dtype=np.float32)
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.autoreset_options = dict(autoreset_options or {})
        self._rngs = [np.random.default_rng() for _ in range(num_envs)]
        self._needs_reset = np.ones(num_envs, dtype=bool)

    # --- what a subclass provides -------------------------------------------------------
    def _reset_ids(self, ids: np.ndarray, options: dict[str, Any]) -> None:
        raise NotImplementedError

    def _step_cores(self, acts: np.ndarray, active: np.ndarray) -> StepResult:
        raise NotImplementedError

    def state(self) -> np.ndarray:
        raise NotImplementedError

    def _infos(self, result: StepResult | None) -> dict[str, Any]:
        raise NotImplementedError

    # --- the protocol -------------------------------------------------------------------
    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        options = dict(options or {})
        ids = reset_ids(self._rngs, seed, options.pop("reset_mask", None))
        self._reset_ids(ids, options)
        return self.state(), self._infos(None)

    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        acts = check_actions(actions, (self.num_envs, 2))
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            resetting = self._needs_reset.copy()
        else:
            resetting = np.zeros(self.num_envs, dtype=bool)
            if self.autoreset_mode == AutoresetMode.DISABLED and self._needs_reset.any():
                raise RuntimeError(
                    "some cars have finished: reset them with options={'reset_mask': ...}"
                )
        active = ~resetting
        result = self._step_cores(acts, active)
        done = result.terminated | result.truncated
        infos = self._infos(result)
        if resetting.any():
            self._reset_ids(np.flatnonzero(resetting), self.autoreset_options)
        obs = self.state()
        if self.autoreset_mode == AutoresetMode.SAME_STEP and done.any():
            infos["final_obs"] = obs.copy()
            infos["_final_obs"] = done.copy()
            self._reset_ids(np.flatnonzero(done), self.autoreset_options)
            obs = self.state()
        else:
            self._needs_reset |= done
        return obs, result.reward.copy(), result.terminated.copy(), result.truncated.copy(), infos


def pick(options: dict[str, Any], i: int, n: int) -> dict[str, Any]:
    """Car i's share of batched options (arrays of shape (n,) or scalars)."""
    out = {}
    for key, value in options.items():
        arr = np.asarray(value)
        out[key] = arr[i] if arr.ndim == 1 and arr.shape[0] == n else value
    return out


def reset_ids(
    rngs: list[np.random.Generator], seed: int | list[int] | None, mask: Any
) -> np.ndarray:
    """The cars a vector reset names (`reset_mask`, default all), their generators reseeded
    when a seed is given: car i like a single env with seed + i, as SyncVectorEnv does."""
    n = len(rngs)
    mask = np.ones(n, dtype=bool) if mask is None else np.asarray(mask)
    if mask.shape != (n,) or mask.dtype != np.bool_:
        raise ValueError(f"reset_mask must be a bool array of shape ({n},)")
    ids = np.flatnonzero(mask)
    if seed is not None:
        seeds = [seed + i for i in range(n)] if isinstance(seed, int) else seed
        if len(seeds) != n:
            raise ValueError(f"seed list must have {n} entries")
        for i in ids:
            rngs[i], _ = seeding.np_random(int(seeds[i]))
    return ids
