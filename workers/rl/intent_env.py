"""A vector driving env whose states end with the reward's intent features."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from workers.rewards.intent import INTENT_SIZE


class IntentObservation:
    """Wraps a vector env of cars (`BatchedDrivingEnv`, autoreset off) whose reward is
    `reward` (a `DrivingReward`): every state returned by `reset` and `step` gets each
    car's `reward.intent(...)` at its station appended (`INTENT_SIZE` values in [-1, 1]).

    The features are read after the env has stepped, so they describe the path the reward
    follows from the next step on (a new lap's path included). Every other attribute is the
    wrapped env's.
    """

    def __init__(self, env: Any, reward: Any) -> None:
        if getattr(env, "autoreset_mode", None) == AutoresetMode.SAME_STEP:
            raise ValueError("IntentObservation does not rewrite final_obs: use autoreset off")
        self.env = env
        self.reward = reward
        base = env.single_observation_space
        ones = np.ones(INTENT_SIZE, dtype=np.float32)
        self.single_observation_space = gym.spaces.Box(
            np.concatenate([base.low, -ones]), np.concatenate([base.high, ones]), dtype=np.float32
        )
        self.observation_space = batch_space(self.single_observation_space, env.num_envs)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.env, name)

    def _with_intent(self, obs: np.ndarray, infos: dict[str, Any]) -> np.ndarray:
        intent = self.reward.intent(np.asarray(infos["station_in_lap"], dtype=np.float64))
        return np.concatenate([np.asarray(obs, dtype=np.float32), intent], axis=1)

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        obs, infos = self.env.reset(**kwargs)
        return self._with_intent(obs, infos), infos

    def step(self, actions: Any) -> tuple[np.ndarray, Any, Any, Any, dict[str, Any]]:
        obs, reward, terminated, truncated, infos = self.env.step(actions)
        return self._with_intent(obs, infos), reward, terminated, truncated, infos
