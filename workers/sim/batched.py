"""Many cars on one road, stepped together: a Gymnasium `VectorEnv` for fast rollouts.

Car i of a batch behaves exactly as a single `DrivingEnv` given the same start and
actions (one code path steps both). All cars share the track and obstacle layout.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode

from workers.sim.cars_vector import CarsVectorEnv, pick
from workers.sim.core import SimCore, StepResult
from workers.sim.layouts import Layout
from workers.sim.reward import RewardFn
from workers.sim.sensor import RANGE_M
from workers.sim.start import start_from_options
from workers.sim.track import Track


class BatchedDrivingEnv(CarsVectorEnv):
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
        self.core = SimCore(num_envs, track, layout, layout_seed, reward_fn, max_rounds, sensor,
                            sensor_range_m, lookahead_features, curvature_preview)  # fmt: skip
        self.track, self.layout = self.core.track, self.core.layout
        self._setup(num_envs, autoreset_mode, autoreset_options, self.core.lookahead_features,
                    self.core.curvature_preview)  # fmt: skip

    def _reset_ids(self, ids: np.ndarray, options: dict[str, Any]) -> None:
        if len(ids) == 0:
            return
        # Per-car random draws come from that car's own generator, as in a single env.
        starts = [start_from_options(pick(options, i, self.num_envs), 1, self._rngs[i],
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

    def _step_cores(self, acts: np.ndarray, active: np.ndarray) -> StepResult:
        return self.core.step(acts, active)

    def state(self) -> np.ndarray:
        return self.core.state()

    def _infos(self, result: StepResult | None) -> dict[str, Any]:
        return self.core.info_arrays(result)
