"""The path-spread curriculum (`RewardConfig.path_spread`, `TrainConfig.path_spread_ramp_minutes`):
the stochastic reward asks for mean + spread · (path − mean), the intent features say the
same, and a training raises the spread from 0 to 1 on its own clock."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.rl.test_intent import LAP_M, SMALL, _batch, _paths
from tests.rl.test_real_sim import flat_reference
from workers.errors import UserError
from workers.pipeline.training import setup_training
from workers.rewards import DrivingReward, RewardConfig
from workers.rewards.intent import INTENT_D_SCALE_M, INTENT_SIZE, INTENT_V_SCALE_KMH
from workers.rl.config import TrainConfig


def _asked_for(spread: float, mode: str = "stochastic") -> tuple[np.ndarray, np.ndarray]:
    """The D and V that car 0, on path 1 (+1 m, +4 km/h past 500 m), is asked for at 600 m
    and 100 m."""
    paths = _paths()
    if mode == "deterministic":
        paths = type(paths)(10.0, paths.D[:1], paths.V[:1], LAP_M)
    reward = DrivingReward(paths, RewardConfig(mode=mode, path_spread=spread))  # type: ignore[arg-type]
    reward.reset(np.array([0, 1]), np.random.default_rng(0))
    reward._path_ids[:] = 1 if mode == "stochastic" else 0
    station = np.array([600.0, 100.0])
    d, v = reward._targets(reward.path_ids, station)
    # The reward itself follows the same targets: its track-position term is 0 where the
    # car is on them.
    batch = _batch(station)
    batch.track_position_m[:] = d
    _, terms = reward(batch)
    assert np.allclose(terms["track_position_match"], 0.0)
    return d, v


def test_the_reward_asks_for_the_mean_plus_the_spread_of_the_offset() -> None:
    # Three paths: mean (3 m, 80 km/h), +1 m / +4 km/h and −1 m / −4 km/h past 500 m.
    np.testing.assert_allclose(_asked_for(1.0), ([4.0, 3.0], [84.0, 80.0]))
    np.testing.assert_allclose(_asked_for(0.5), ([3.5, 3.0], [82.0, 80.0]))
    np.testing.assert_allclose(_asked_for(0.0), ([3.0, 3.0], [80.0, 80.0]))
    # One path (the means): nothing to spread.
    np.testing.assert_allclose(_asked_for(0.0, "deterministic"), ([3.0, 3.0], [80.0, 80.0]))


def test_the_intent_features_tell_the_spread_the_reward_asks_for() -> None:
    def told(spread: float) -> np.ndarray:
        reward = DrivingReward(_paths(), RewardConfig(mode="stochastic", path_spread=spread))
        reward.reset(np.array([0]), np.random.default_rng(0))
        reward._path_ids[:] = 1
        return reward.intent(np.array([600.0]))

    full = told(1.0)
    assert full.shape == (1, INTENT_SIZE) and np.abs(full).max() > 0.4
    np.testing.assert_allclose(told(0.25), 0.25 * full, atol=1e-6)
    assert not told(0.0).any()


def test_the_ramp_and_its_errors() -> None:
    stochastic = RewardConfig(mode="stochastic")
    config = TrainConfig(path_spread_ramp_minutes=10.0, reward=stochastic, **SMALL)
    assert [config.path_spread_at(m) for m in (0.0, 2.5, 10.0, 25.0)] == [0.0, 0.25, 1.0, 1.0]
    assert TrainConfig(**SMALL).path_spread_at(0.0) == 1.0  # no ramp: the expert's spread
    with pytest.raises(UserError, match="path_spread must be within 0-1"):
        RewardConfig(mode="stochastic", path_spread=1.5)
    with pytest.raises(UserError, match="more than 0 minutes"):
        TrainConfig(path_spread_ramp_minutes=0.0, reward=stochastic)
    with pytest.raises(UserError, match="--mode stochastic"):
        TrainConfig(path_spread_ramp_minutes=5.0, reward=RewardConfig(mode="deterministic"))
    old = RewardConfig().to_dict()
    del old["path_spread"]  # a checkpoint from before the option: the full spread
    assert RewardConfig.from_dict(old).path_spread == 1.0


def test_a_training_raises_the_spread_on_its_clock(tmp_path: Path) -> None:
    ref = flat_reference(tmp_path / "ref.npz")
    config = TrainConfig(
        path_spread_ramp_minutes=1.0, intent_features=True, reference_path=str(ref),
        reward=RewardConfig(mode="stochastic"), total_steps=1024, batch_size=256, **SMALL,
    )  # fmt: skip
    trainer = setup_training(config, tmp_path / "run", progress=False)
    reward = trainer.env.reward  # the IntentObservation's: the reward the cars are paid by
    assert reward.config is trainer.config.reward
    trainer.elapsed_s = 15.0  # a quarter of the ramp
    row = trainer.iteration()
    assert row["charts/path_spread"] == pytest.approx(0.25)
    assert reward.config.path_spread == pytest.approx(0.25)
    # What the policy saw at the end of the rollout: at most a quarter of the largest
    # offset of the paths from their mean, and not nothing.
    paths, mean = reward.reference, reward._mean
    seen = np.abs(trainer.obs[:, -INTENT_SIZE:])
    d_most = np.abs(paths.D - mean.D).max() / INTENT_D_SCALE_M
    v_most = np.abs(paths.V - mean.V).max() / INTENT_V_SCALE_KMH
    assert seen.max() > 0 and v_most > 1.0  # at the full spread some V offsets would clip
    assert (seen[:, :5] <= 0.25 * d_most + 1e-6).all()
    assert (seen[:, 5:] <= 0.25 * v_most + 1e-6).all()
    trainer.elapsed_s = 90.0
    assert trainer.iteration()["charts/path_spread"] == 1.0
