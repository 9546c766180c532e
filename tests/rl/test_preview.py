"""`TrainConfig.curvature_preview`: the policy's input, resuming, and fine-tuning a policy
that lacked it (its new input columns start at zero)."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from workers.errors import UserError
from workers.pipeline.training import load_policy_weights, training_env
from workers.rl.checkpoint import load_policy, policy_from_config, save_checkpoint
from workers.rl.config import TrainConfig

SMALL = {"hidden_sizes": (16, 16), "num_envs": 4, "minibatch_size": 256, "rsi": False}


def _save(path: Path, config: TrainConfig, seed: int = 0) -> tuple[Path, torch.nn.Module]:
    torch.manual_seed(seed)
    policy = policy_from_config(config)
    save_checkpoint(path, {"config": config.to_dict(), "model": policy.state_dict()})
    return path, policy


def test_the_policy_input_follows_the_option(tmp_path: Path) -> None:
    assert policy_from_config(TrainConfig(curvature_preview=True, **SMALL)).obs_dim == 316
    both = TrainConfig(curvature_preview=True, lookahead_features=True, n_components=3, **SMALL)
    policy = policy_from_config(both)
    assert policy.actor[0].in_features == policy.critic[0].in_features == 323
    assert policy.mixer is not None and policy.mixer[0].in_features == 323
    # Old checkpoints have no such field: no preview.
    old = TrainConfig(**SMALL).to_dict()
    del old["curvature_preview"]
    assert TrainConfig.from_dict(old).curvature_preview is False
    path, _ = _save(tmp_path / "on.pt", TrainConfig(curvature_preview=True, **SMALL))
    policy, config, _ = load_policy(path)
    assert config.curvature_preview and policy.obs_dim == 316


@pytest.mark.parametrize("lookahead", [False, True])
def test_a_fine_tune_with_the_preview_starts_as_the_checkpoint_drives(
    tmp_path: Path, lookahead: bool
) -> None:
    base = TrainConfig(lookahead_features=lookahead, n_components=3, **SMALL)
    src, old = _save(tmp_path / "src.pt", base, seed=1)
    wide_config = TrainConfig.from_dict({**base.to_dict(), "curvature_preview": True})
    torch.manual_seed(2)
    wide = policy_from_config(wide_config)
    added = load_policy_weights(wide, src, wide_config)
    assert added == [f"curvature_preview_{d}m" for d in (0, 50, 100, 150, 200, 250)]
    env = training_env(wide_config, None)
    obs, _ = env.reset(seed=0, options={"random_start": True})
    n_old = old.obs_dim
    assert obs.shape == (4, n_old + 6)
    x = torch.from_numpy(obs)
    with torch.no_grad():
        a, b = old.mixture(x[:, :n_old]), wide.mixture(x)
        assert torch.allclose(a.mean, b.mean, atol=1e-6)
        assert torch.allclose(a.var, b.var) and torch.allclose(a.log_weights, b.log_weights)
        assert torch.allclose(old.value(x[:, :n_old]), wide.value(x), atol=1e-6)
        # The new columns are zero and the old ones are the checkpoint's.
        w = wide.actor[0].weight
        assert torch.count_nonzero(w[:, n_old:]) == 0
        assert torch.equal(w[:, :n_old], old.actor[0].weight)
    # A fine-tune with the same inputs widens nothing.
    same = policy_from_config(base)
    assert load_policy_weights(same, src, base) == []


def test_a_fine_tune_cannot_drop_an_input_the_checkpoint_read(tmp_path: Path) -> None:
    src, _ = _save(tmp_path / "src.pt", TrainConfig(lookahead_features=True, **SMALL))
    # 310 + 6 inputs: fewer than the checkpoint's 317, and without its look-ahead ones.
    config = TrainConfig(curvature_preview=True, **SMALL)
    with pytest.raises(UserError, match="lookahead_features / curvature_preview"):
        load_policy_weights(policy_from_config(config), src, config)


def test_a_run_resumes_only_with_the_checkpoints_preview(tmp_path: Path) -> None:
    from workers.rl.train import Trainer

    on = TrainConfig(curvature_preview=True, **SMALL)
    off = TrainConfig(**SMALL)
    with pytest.raises(ValueError, match="curvature_preview=False"):
        Trainer(off, tmp_path / "a", training_env(on, None))
    trainer = Trainer(on, tmp_path / "a", training_env(on, None))
    path = trainer.save()
    with pytest.raises(ValueError, match="curvature_preview=True"):
        Trainer(off, tmp_path / "b", training_env(off, None)).load(path)
