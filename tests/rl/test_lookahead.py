"""`TrainConfig.lookahead_features`: the policy's input, checkpoints, a short real training."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from tests.rl.test_real_sim import short_training
from workers.cli.main import main
from workers.rl.checkpoint import load_policy, policy_from_config, save_checkpoint
from workers.rl.config import TrainConfig

SMALL = {"hidden_sizes": (16, 16), "num_envs": 8, "minibatch_size": 256}


def _save(path: Path, config: dict) -> Path:
    policy = policy_from_config(TrainConfig.from_dict(config))
    return save_checkpoint(path, {"config": config, "model": policy.state_dict()})


def test_the_policy_input_follows_the_option() -> None:
    assert policy_from_config(TrainConfig(**SMALL)).obs_dim == 310
    policy = policy_from_config(TrainConfig(lookahead_features=True, **SMALL))
    assert policy.obs_dim == 317
    assert policy.actor[0].in_features == policy.critic[0].in_features == 317


def test_checkpoints_keep_the_option_and_old_ones_load_without_it(tmp_path: Path) -> None:
    on = TrainConfig(lookahead_features=True, **SMALL).to_dict()
    policy, config, _ = load_policy(_save(tmp_path / "on.pt", on))
    assert config.lookahead_features is True and policy.obs_dim == 317
    assert policy.mixture(torch.zeros(2, 317)).mean.shape == (2, 3, 2)
    # A checkpoint written before the option existed has no such field: a 310-input policy.
    old = TrainConfig(**SMALL).to_dict()
    del old["lookahead_features"]
    policy, config, _ = load_policy(_save(tmp_path / "old.pt", old))
    assert config.lookahead_features is False and policy.obs_dim == 310


def test_a_trainer_refuses_an_env_of_the_wrong_state_size(tmp_path: Path) -> None:
    from workers.pipeline.training import training_env
    from workers.rl.train import Trainer

    config = TrainConfig(lookahead_features=True, rsi=False, **SMALL)
    plain = TrainConfig(rsi=False, **SMALL)
    with pytest.raises(ValueError, match="lookahead_features=True"):
        Trainer(config, tmp_path, training_env(plain, None))
    trainer = Trainer(config, tmp_path, training_env(config, None))
    assert trainer.policy.obs_dim == trainer.env.single_observation_space.shape[0] == 317


def test_train_with_road_features_then_evaluate_rebuilds_the_state(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ckpt = short_training(tmp_path, "--lookahead-features", "--curvature-preview")
    policy, config, state = load_policy(ckpt)
    assert config.lookahead_features and config.curvature_preview
    assert state["global_step"] == 512 and policy.obs_dim == 317 + 6
    capsys.readouterr()
    # The evaluation env is built from the checkpoint's config: a 310-value state would
    # not fit the policy's 323 inputs.
    assert main(["evaluate", str(ckpt), "--rounds", "1", "--json", "--no-scorecard"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["rounds_completed"] == 0 and "speed_bias_kmh" in out
