"""Shared builders: a small trainer on the fake batched env."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.rl.fake_env import LAP_M, FakeBatchedEnv, toy_reference
from workers.rewards import DrivingReward, RewardConfig
from workers.rl.config import TrainConfig
from workers.rl.rsi import ReferenceStateSampler
from workers.rl.train import Trainer


def small_config(**kw: Any) -> TrainConfig:
    base: dict[str, Any] = {
        "total_steps": 2_000,
        "seed": 7,
        "num_envs": 4,
        "hidden_sizes": (64, 64),
        "batch_size": 64,
        "minibatch_size": 32,
        "max_batch_size": 512,
        "reward": RewardConfig(mode="deterministic"),
        "reward_scale": 0.01,
        "checkpoint_every_updates": 1000,
    }
    base.update(kw)
    return TrainConfig(**base)


def toy_rsi() -> ReferenceStateSampler:
    s = np.arange(0.0, LAP_M, 1.0)
    return ReferenceStateSampler(s, np.full(s.size, 3.0), speed_range_kmh=(30.0, 90.0))


def make_toy_trainer(config: TrainConfig, out: Path) -> Trainer:
    reward = DrivingReward(toy_reference(), config.reward)
    env = FakeBatchedEnv(config.num_envs, reward, max_rounds=config.max_rounds)
    return Trainer(config, out, env, toy_rsi() if config.rsi else None)


@pytest.fixture
def toy_trainer(tmp_path: Path) -> Trainer:
    return make_toy_trainer(small_config(), tmp_path)
