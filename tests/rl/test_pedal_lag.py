"""The pedal's lag (`TrainConfig.torque_lag_s`, `workers.rl.pedal_lag`): the car's torque
follows the policy's command as the synthetic driver's foot follows its pedal, in training
and in every evaluation of such a policy."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import workers.sim as sim
from tests.rl.test_real_sim import short_training
from workers.errors import UserError
from workers.human.driver import DT_S, PEDAL_SMOOTHING_S
from workers.pipeline.evaluation import policy_env
from workers.rl.checkpoint import load_policy
from workers.rl.config import TrainConfig
from workers.rl.evaluate import drive
from workers.rl.pedal_lag import TorqueLag, with_torque_lag
from workers.sim.lag import lag_factor


def _env(n: int = 2) -> TorqueLag:
    env = sim.BatchedDrivingEnv(n, autoreset_mode="disabled", max_rounds=1)
    return TorqueLag(env, PEDAL_SMOOTHING_S)


def test_the_lag_is_the_synthetic_drivers_pedal_filter() -> None:
    # workers.human.driver: torque += beta * (pedal - torque), beta = dt / (0.3 s + dt):
    # each 0.1 s step closes a quarter of the gap.
    assert lag_factor(PEDAL_SMOOTHING_S) == pytest.approx(DT_S / (PEDAL_SMOOTHING_S + DT_S))
    assert lag_factor(PEDAL_SMOOTHING_S) == pytest.approx(0.25)
    assert lag_factor(0.0) == 1.0
    with pytest.raises(ValueError, match="0 s"):
        lag_factor(-0.1)


def test_a_held_command_reaches_the_car_step_by_step_and_steering_does_not_lag() -> None:
    env = _env()
    env.reset(seed=0)
    beta = lag_factor(PEDAL_SMOOTHING_S)
    seen = []
    for _ in range(4):
        _, _, _, _, infos = env.step(np.array([[0.2, 1.0], [-0.1, -0.5]]))
        seen.append(infos["torque"].copy())
        np.testing.assert_allclose(infos["steering"], [0.2, -0.1])
    k = np.arange(1, 5)[:, None]
    expect = np.array([1.0, -0.5]) * (1.0 - (1.0 - beta) ** k)
    np.testing.assert_allclose(np.array(seen), expect, rtol=1e-6)


def test_a_command_beyond_the_pedal_counts_as_the_pedal_floored() -> None:
    env = _env(1)
    env.reset(seed=0)
    _, _, _, _, infos = env.step(np.array([[0.0, 7.0]]))
    assert infos["torque"][0] == pytest.approx(lag_factor(PEDAL_SMOOTHING_S))


def test_a_reset_car_starts_from_the_simulators_torque_and_the_others_go_on() -> None:
    env = _env()
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.array([[0.0, 1.0], [0.0, 1.0]]))
    before = env.core.torque.copy()
    env.reset(options={"reset_mask": np.array([True, False])})
    _, _, _, _, infos = env.step(np.array([[0.0, 1.0], [0.0, 1.0]]))
    beta = lag_factor(PEDAL_SMOOTHING_S)
    # The reset car's torque is the simulator's start value (0), not where it was.
    assert infos["torque"][0] == pytest.approx(beta)
    assert infos["torque"][1] == pytest.approx(before[1] + beta * (1.0 - before[1]), rel=1e-6)


def test_no_lag_leaves_the_env_as_it_is() -> None:
    env = sim.BatchedDrivingEnv(1, autoreset_mode="disabled")
    assert with_torque_lag(env, 0.0) is env and with_torque_lag(env, None) is env
    assert isinstance(with_torque_lag(env, 0.3), TorqueLag)


@pytest.mark.parametrize("lag", [-0.1, 60.0])
def test_a_lag_out_of_range_is_refused_by_name(lag: float) -> None:
    with pytest.raises(UserError, match="torque_lag_s"):
        TrainConfig(torque_lag_s=lag)


def test_a_policy_trained_with_a_lag_drives_every_evaluation_with_it(tmp_path: Path) -> None:
    ckpt = short_training(tmp_path, "--set", "torque_lag_s=0.3")
    policy, config, _ = load_policy(ckpt)
    assert config.torque_lag_s == 0.3
    env = policy_env(config, {}, "paper", "paper17", None, 1)
    assert isinstance(env, TorqueLag) and env.lag_s == 0.3
    trace, _, _, _ = drive(policy, env, 1, "stochastic", seed=3, max_attempts=1)
    steps = np.abs(np.diff(trace["torque"]))
    # Sampled commands jump by up to 2; the car's torque moves at most beta of that.
    assert len(steps) > 10 and steps.max() <= 2.0 * lag_factor(0.3) + 1e-6
    # Without the option (a checkpoint from before it), the command is the torque.
    config.torque_lag_s = 0.0
    assert not isinstance(policy_env(config, {}, "paper", "paper17", None, 1), TorqueLag)
