"""Many cars on one road, stepped together: a Gymnasium `VectorEnv` for fast rollouts.

Car i of a batch behaves exactly as a single `DrivingEnv` given the same start and
actions (one code path steps both). All cars share the track and obstacle layout.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from workers.sim.core import SimCore, StepResult
from workers.sim.env import check_actions
from workers.sim.layouts import Layout
from workers.sim.observation import state_bounds
from workers.sim.reward import RewardFn
from workers.sim.sensor import RANGE_M
from workers.sim.start import start_from_options
from workers.sim.track import Track

_MODES = {m.value: m for m in AutoresetMode} | {
    "next_step": AutoresetMode.NEXT_STEP,
    "same_step": AutoresetMode.SAME_STEP,
    "disabled": AutoresetMode.DISABLED,
}


class BatchedDrivingEnv(VectorEnv):
    """`num_envs` cars of `DrivingEnv` (see its docstring for spaces, rewards and ends).

    `reset(options=...)` takes the same start keys as the single env, each a number or
    an array of shape (num_envs,), plus `reset_mask` (bool, (num_envs,)) to reset only
    some cars. `autoreset_mode`: "next_step" (Gymnasium's default: a finished car is
    reset by the following `step`), "same_step" (reset at once; `infos["final_obs"]`
    holds the last observation) or "disabled" (reset finished cars with `reset_mask`).
    Automatic resets use `autoreset_options` (for instance `{"random_start": True}`).
    `sensor_range_m`: the field of view (paper: 300 m), `lookahead_features` (road data
    past it) and `curvature_preview` (the curvature just ahead), as in `DrivingEnv`.
    """

    def __init__(
        self,
        num_envs: int,
        track: str | Track = "paper",
        layout: str | Layout = "paper17",
        layout_seed: int | None = None,
        reward_fn: RewardFn | None = None,
        max_rounds: int = 2,
        sensor: str = "analytic",
        autoreset_mode: str | AutoresetMode = "next_step",
        autoreset_options: dict[str, Any] | None = None,
        sensor_range_m: float = RANGE_M,
        lookahead_features: bool = False,
        curvature_preview: bool = False,
    ) -> None:
        key = autoreset_mode.value if isinstance(autoreset_mode, AutoresetMode) else autoreset_mode
        if key not in _MODES:
            raise ValueError(
                f"unknown autoreset_mode {autoreset_mode!r}; "
                "choose 'next_step', 'same_step' or 'disabled'"
            )
        self.autoreset_mode = _MODES[key]
        self.metadata = {"autoreset_mode": self.autoreset_mode}
        self.core = SimCore(num_envs, track, layout, layout_seed, reward_fn, max_rounds, sensor,
                            sensor_range_m, lookahead_features, curvature_preview)  # fmt: skip
        self.track, self.layout = self.core.track, self.core.layout
        self.num_envs = num_envs
        low, high = state_bounds(self.core.lookahead_features, self.core.curvature_preview)
        self.single_observation_space = gym.spaces.Box(low, high, dtype=np.float32)
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.autoreset_options = dict(autoreset_options or {})
        self._rngs = [np.random.default_rng() for _ in range(num_envs)]
        self._needs_reset = np.ones(num_envs, dtype=bool)

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        options = dict(options or {})
        ids = reset_ids(self._rngs, seed, options.pop("reset_mask", None))
        self._reset_ids(ids, options)
        return self.core.state(), self._infos(None)

    def _reset_ids(self, ids: np.ndarray, options: dict[str, Any]) -> None:
        if len(ids) == 0:
            return
        # Per-car random draws come from that car's own generator, as in a single env.
        starts = [start_from_options(_pick(options, i, self.num_envs), 1, self._rngs[i],
                                     self.track, self.core.clearance) for i in ids]  # fmt: skip
        start = type(starts[0])(
            *(
                np.concatenate([getattr(s, f) for s in starts])
                for f in starts[0].__dataclass_fields__
            )
        )
        self.core.validate_start(start, ids)
        for k, i in enumerate(ids):
            one = type(start)(*(getattr(start, f)[k : k + 1] for f in start.__dataclass_fields__))
            self.core.reset(np.array([i]), one, self._rngs[i])
        self._needs_reset[ids] = False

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
        result = self.core.step(acts, active)
        done = result.terminated | result.truncated
        infos = self._infos(result)
        if resetting.any():
            self._reset_ids(np.flatnonzero(resetting), self.autoreset_options)
        obs = self.core.state()
        if self.autoreset_mode == AutoresetMode.SAME_STEP and done.any():
            infos["final_obs"] = obs.copy()
            infos["_final_obs"] = done.copy()
            self._reset_ids(np.flatnonzero(done), self.autoreset_options)
            obs = self.core.state()
        else:
            self._needs_reset |= done
        return obs, result.reward.copy(), result.terminated.copy(), result.truncated.copy(), infos

    def _infos(self, result: StepResult | None) -> dict[str, Any]:
        return self.core.info_arrays(result)


def _pick(options: dict[str, Any], i: int, n: int) -> dict[str, Any]:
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
