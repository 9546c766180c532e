"""A vector driving env whose torque command reaches the car through a pedal's lag.

The policy's torque output is a command; the car's torque follows it through a first-order
lag, the same discrete filter (`workers.sim.lag`) as the synthetic driver's foot
(`workers.human.driver`). A person's pedal cannot jump from one 0.1 s step to the next; a
policy's output can, and the throttle's steps are what tells the agent from the expert
(README, "What gives the intent agent away").

The state stays Markov: it carries the car's current torque (`OBS_NAMES` "torque"), which is
the filter's state, so the wrapper reads it back from every observation instead of keeping
its own copy (a car reset by `reset_mask` starts from the torque the simulator gives it).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from workers.sim.lag import lag_factor
from workers.sim.observation import OBS_NAMES

TORQUE_INDEX = OBS_NAMES.index("torque")  # in the state's current observation


class TorqueLag:
    """Wraps a vector env of cars (`BatchedDrivingEnv` or `PooledDrivingEnv`, states as in
    `workers.sim.observation`): each step's torque command (clipped to [-1, 1]) moves the
    car's torque by `lag_factor(lag_s)` of the way from where it is. Steering is passed on
    unchanged. Every other attribute is the wrapped env's.
    """

    def __init__(self, env: Any, lag_s: float) -> None:
        self.env = env
        self.lag_s = float(lag_s)
        self.beta = lag_factor(self.lag_s)
        self._torque = np.zeros(int(env.num_envs))

    def __getattr__(self, name: str) -> Any:
        return getattr(self.env, name)

    def _read(self, obs: Any) -> None:
        self._torque = np.asarray(obs, dtype=np.float64)[:, TORQUE_INDEX].copy()

    def applied(self, actions: Any) -> np.ndarray:
        """The actions the car gets for `actions` (the policy's commands) from here."""
        out = np.array(actions, dtype=np.float64, copy=True).reshape(len(self._torque), 2)
        command = np.clip(out[:, 1], -1.0, 1.0)
        out[:, 1] = self._torque + self.beta * (command - self._torque)
        return out

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        obs, infos = self.env.reset(**kwargs)
        self._read(obs)
        return obs, infos

    def step(self, actions: Any) -> tuple[np.ndarray, Any, Any, Any, dict[str, Any]]:
        obs, reward, terminated, truncated, infos = self.env.step(self.applied(actions))
        self._read(obs)
        return obs, reward, terminated, truncated, infos


def with_torque_lag(env: Any, lag_s: float | None) -> Any:
    """`env` wrapped in `TorqueLag` for a policy trained with `torque_lag_s`; `env` itself
    for none (0 or None: checkpoints from before the option)."""
    return TorqueLag(env, lag_s) if lag_s else env
