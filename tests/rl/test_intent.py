"""Intent features (`TrainConfig.intent_features`): the policy is told its stochastic
reward's path; paths drawn anew per lap; the policy's input, fine-tuning, a short real
training and its evaluation."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from tests.rl.test_real_sim import flat_reference, short_training
from workers.cli.main import main
from workers.errors import UserError
from workers.pipeline.evaluation import intent_reward, policy_env
from workers.pipeline.training import load_policy_weights, training_env
from workers.rewards import DrivingReward, ReferencePaths, RewardConfig
from workers.rewards.intent import (
    INTENT_D_SCALE_M,
    INTENT_NAMES,
    INTENT_OFFSETS_M,
    INTENT_SIZE,
    INTENT_V_SCALE_KMH,
    intent_features,
)
from workers.rl.checkpoint import load_policy, policy_from_config, save_checkpoint
from workers.rl.config import TrainConfig
from workers.rl.inputs import input_names, input_size
from workers.rl.intent_env import IntentObservation
from workers.sim.reward import StepBatch

SMALL = {"hidden_sizes": (16, 16), "num_envs": 4, "minibatch_size": 256, "rsi": False}
STOCHASTIC = {"reward": RewardConfig(mode="stochastic")}
LAP_M = 1000.0


def _paths() -> ReferencePaths:
    """Three paths on a 10 m grid: the mean at D 3 m, 80 km/h; path 1 one metre right and
    4 km/h faster from station 500 m on; path 2 as far the other way."""
    g = int(LAP_M / 10)
    d, v = np.full((3, g), 3.0), np.full((3, g), 80.0)
    half = np.arange(g) * 10.0 >= 500.0
    d[1, half], v[1, half] = 4.0, 84.0
    d[2, half], v[2, half] = 2.0, 76.0
    return ReferencePaths(10.0, d, v, LAP_M)


def test_the_features_are_the_path_against_the_mean_ahead() -> None:
    stations = np.array([0.0, 450.0, 600.0])
    out = intent_features(_paths(), np.array([1, 1, 2]), stations)
    assert out.shape == (3, INTENT_SIZE) and out.dtype == np.float32
    assert len(INTENT_NAMES) == INTENT_SIZE == 2 * len(INTENT_OFFSETS_M)
    ahead = stations[:, None] + np.array(INTENT_OFFSETS_M)
    # Path 1 lies +1 m, +4 km/h off the mean past 500 m (between grid points: linear).
    d_off = np.interp(ahead, [0, 490, 500, 1000], [0, 0, 1.0, 1.0])
    expect_d = d_off / INTENT_D_SCALE_M * np.array([[1], [1], [-1]])
    expect_v = 4 * d_off / INTENT_V_SCALE_KMH * np.array([[1], [1], [-1]])
    np.testing.assert_allclose(out[:, :5], expect_d, atol=1e-6)
    np.testing.assert_allclose(out[:, 5:], expect_v, atol=1e-6)
    # The mean's own features, and the deterministic reward's (one path, the mean), are 0.
    mean = ReferencePaths(10.0, np.full((1, 100), 3.0), np.full((1, 100), 80.0), LAP_M)
    assert not intent_features(mean, np.zeros(3, int), stations).any()


def _batch(station: np.ndarray) -> StepBatch:
    n = station.size
    z = np.zeros(n)
    return StepBatch(station, station % LAP_M, z + 3, z + 80, z, z, z, z, np.zeros(n, bool))


def _laps_driven(config: RewardConfig, seed: int) -> list[int]:
    paths = ReferencePaths(10.0, np.zeros((50, 100)), np.full((50, 100), 80.0), LAP_M)
    reward = DrivingReward(paths, config)
    reward.reset(np.array([0]), np.random.default_rng(seed))
    seen = [int(reward.path_ids[0])]
    for s in np.arange(100.0, 6000.0, 100.0):
        reward(_batch(np.array([s])))
        seen.append(int(reward.path_ids[0]))
    return seen


def test_a_new_path_each_lap_only_when_asked() -> None:
    per_lap = _laps_driven(RewardConfig(mode="stochastic", path_per_lap=True), seed=3)
    per_episode = _laps_driven(RewardConfig(mode="stochastic"), seed=3)
    assert len(set(per_episode)) == 1  # the paper: one path for the whole episode
    assert per_lap[0] == per_episode[0]  # the episode's first path is drawn the same way
    # Six laps started (station 0-5,900 m): the path changes only where a lap begins.
    changes = [i for i in range(1, len(per_lap)) if per_lap[i] != per_lap[i - 1]]
    assert changes and all(i % 10 == 0 for i in changes) and len(set(per_lap)) >= 4
    # The same generator gives the same paths (exact resume and seeded evaluations).
    assert per_lap == _laps_driven(RewardConfig(mode="stochastic", path_per_lap=True), seed=3)


def test_the_option_asks_for_the_stochastic_reward_on_one_road() -> None:
    with pytest.raises(UserError, match="--mode stochastic"):
        TrainConfig(intent_features=True, reward=RewardConfig(mode="deterministic"))
    with pytest.raises(UserError, match="one road"):
        TrainConfig(intent_features=True, layout_pool=["paper17", "gaussian"], **STOCHASTIC)
    on = TrainConfig(intent_features=True, curvature_preview=True, **STOCHASTIC, **SMALL)
    assert input_size(on) == 310 + 6 + INTENT_SIZE == policy_from_config(on).obs_dim
    assert input_names(on)[-INTENT_SIZE:] == list(INTENT_NAMES)
    old = TrainConfig(**SMALL).to_dict()
    del old["intent_features"]  # a checkpoint from before the option
    assert input_size(TrainConfig.from_dict(old)) == 310


def test_the_wrapped_env_appends_the_rewards_features(tmp_path: Path) -> None:
    ref = flat_reference(tmp_path / "ref.npz")
    config = TrainConfig(intent_features=True, reference_path=str(ref), **STOCHASTIC, **SMALL)
    reward = intent_reward(config, {})
    env = IntentObservation(training_env(config, reward), reward)
    assert env.single_observation_space.shape == (input_size(config),)
    obs, infos = env.reset(seed=0)
    assert obs.shape == (4, 320) and env.observation_space.contains(obs)
    for _ in range(5):
        obs, _, _, _, infos = env.step(np.tile([0.0, 0.3], (4, 1)))
    np.testing.assert_array_equal(obs[:, -INTENT_SIZE:], reward.intent(infos["station_in_lap"]))
    assert np.abs(obs[:, -INTENT_SIZE:]).max() > 0  # the flat reference's paths are noisy
    assert env.track is env.env.track  # everything else is the wrapped env's


def test_a_fine_tune_with_intent_starts_as_the_checkpoint_drives(tmp_path: Path) -> None:
    plain = TrainConfig(**STOCHASTIC, **SMALL)
    torch.manual_seed(0)
    before = policy_from_config(plain)
    save_checkpoint(tmp_path / "p.pt", {"config": plain.to_dict(), "model": before.state_dict()})
    wide_config = TrainConfig(intent_features=True, **STOCHASTIC, **SMALL)
    wide = policy_from_config(wide_config)
    added = load_policy_weights(wide, tmp_path / "p.pt", wide_config)
    assert added == list(INTENT_NAMES)
    x = torch.randn(5, 310)
    told = torch.cat([x, torch.rand(5, INTENT_SIZE) * 2 - 1], dim=1)
    with torch.no_grad():
        # Equal up to the summation order of a wider matrix product.
        assert torch.allclose(before.mixture(x).mean, wide.mixture(told).mean, atol=1e-6)
        assert torch.allclose(before.value(x), wide.value(told), atol=1e-6)
        assert torch.count_nonzero(wide.actor[0].weight[:, 310:]) == 0


def test_an_intent_policy_without_an_expert_path_is_refused() -> None:
    config = TrainConfig(intent_features=True, **STOCHASTIC, **SMALL)
    with pytest.raises(UserError, match="intent_features"):
        policy_env(config, {}, "paper", "paper17", None, 1)
    assert intent_reward(TrainConfig(**SMALL), {}) is None  # no intent, no reward


def test_train_with_intent_then_evaluate_tells_the_policy_paths(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ckpt = short_training(tmp_path, "--mode", "stochastic", "--intent-features")
    policy, config, state = load_policy(ckpt)
    assert config.intent_features and state["global_step"] == 512
    assert policy.obs_dim == 310 + INTENT_SIZE
    capsys.readouterr()
    assert main(["evaluate", str(ckpt), "--rounds", "1", "--json", "--no-scorecard"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert "speed_bias_kmh" in out
    # On another road without a band it would be told the training road's paths: refused.
    elsewhere = ["--track", "gen314", "--layout", "alternating", "--layout-seed", "1"]
    rc = main(["evaluate", str(ckpt), *elsewhere, "--rounds", "1", "--no-human-band",
               "--no-scorecard"])  # fmt: skip
    assert rc == 2 and "drop --no-human-band" in capsys.readouterr().err
