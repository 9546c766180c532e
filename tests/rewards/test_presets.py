"""The paper preset keeps the paper's reward; the default adds the speed-cap term."""

from __future__ import annotations

import numpy as np
import pytest

from workers.rewards import DrivingReward, ReferencePaths, RewardConfig
from workers.rewards.config import preset_weights
from workers.rewards.terms import TermInputs, cap_excess_torque, hold_torque
from workers.sim.car import ACCEL_MAX_MPS2, DRAG_PER_M, ROLLING_MPS2


def test_paper_preset_is_the_papers_equation() -> None:
    cfg = RewardConfig.from_preset("paper", "stochastic")
    assert cfg.weights == {
        "speed_match": 1.0,
        "track_position_match": 20.0,
        "steering_smoothness": 100.0,
        "torque_smoothness": 10.0,
    }
    assert cfg.termination_reward == -100.0 and cfg.termination_replaces
    assert cfg.mode == "stochastic" and cfg.preset() == "paper"


def test_default_is_drivelab_paper_plus_cap_term() -> None:
    cfg = RewardConfig()
    assert cfg.preset() == "drivelab"
    assert cfg.weights == {**preset_weights("paper"), "cap_excess_torque": 20.0}
    assert RewardConfig(weights={"speed_match": 2.0}).preset() is None
    with pytest.raises(ValueError, match="unknown reward preset"):
        RewardConfig.from_preset("fast")


def _inputs(speed: list[float], torque: list[float]) -> TermInputs:
    n = len(speed)
    z = np.zeros(n)
    return TermInputs(np.array(speed), z, z, np.array(torque), z, z, z + 90.0, z)


def test_cap_term_charges_only_the_torque_the_cap_absorbed() -> None:
    v100 = 100.0 / 3.6
    hold = (DRAG_PER_M * v100**2 + ROLLING_MPS2) / ACCEL_MAX_MPS2
    assert hold_torque(np.array([100.0]))[0] == pytest.approx(hold)
    assert 0.25 < hold < 0.35  # ≈ 0.31: most of the throttle range holds the cap
    x = _inputs([100.0, 100.0, 100.0, 99.0, 60.0], [1.0, 0.5, 0.2, 1.0, 1.0])
    np.testing.assert_allclose(
        cap_excess_torque(x), [-(1.0 - hold), -(0.5 - hold), 0.0, 0.0, 0.0], atol=1e-12
    )


def test_cap_term_enters_the_reward_with_its_weight() -> None:
    ref = ReferencePaths(1.0, np.zeros((1, 100)), np.full((1, 100), 90.0), 100.0)

    class Batch:
        station_m = station_in_lap_m = np.array([10.0])
        track_position_m = np.array([0.0])
        speed_kmh = np.array([100.0])
        steering = prev_steering = np.array([0.0])
        torque = prev_torque = np.array([0.8])
        terminated = np.array([False])

    paper_total, _ = DrivingReward(ref, RewardConfig.from_preset("paper"))(Batch())
    total, terms = DrivingReward(ref, RewardConfig())(Batch())
    excess = 0.8 - float(hold_torque(np.array([100.0]))[0])
    assert terms["cap_excess_torque"][0] == pytest.approx(-20.0 * excess)
    assert total[0] == pytest.approx(paper_total[0] - 20.0 * excess)
    assert paper_total[0] == pytest.approx(80.0)  # 90 - |90 - 100|


def test_shaped_preset_adds_the_speed_shaping_term() -> None:
    cfg = RewardConfig.from_preset("shaped", "stochastic")
    assert cfg.weights == {**preset_weights("drivelab"), "speed_error_decrease": 20.0}
    assert cfg.preset() == "shaped"


def test_speed_shaping_pays_the_step_that_closes_the_gap_and_telescopes() -> None:
    """Human speed 90 km/h; a car going 100 → 96 → 93 → 95 is paid 20 × (4, 3, -2) after its
    first step, nothing on the first step of an episode, and the sum over the episode is the
    change of the error from its first step to its last (potential-based: no speed pays)."""
    ref = ReferencePaths(1.0, np.zeros((1, 100)), np.full((1, 100), 90.0), 100.0)
    reward = DrivingReward(ref, RewardConfig(weights={"speed_error_decrease": 20.0}))
    reward.reset(np.array([0]), np.random.default_rng(0))

    def step(speed: float) -> float:
        class Batch:
            station_m = station_in_lap_m = np.array([10.0])
            track_position_m = np.array([0.0])
            speed_kmh = np.array([speed])
            steering = prev_steering = np.array([0.0])
            torque = prev_torque = np.array([0.3])
            terminated = np.array([False])

        return float(reward(Batch())[1]["speed_error_decrease"][0])

    paid = [step(v) for v in (100.0, 96.0, 93.0, 95.0)]
    np.testing.assert_allclose(paid, [0.0, 80.0, 60.0, -40.0])
    assert sum(paid) == pytest.approx(20.0 * (abs(90 - 100) - abs(90 - 95)))
    reward.reset(np.array([0]), np.random.default_rng(0))  # a new episode: no previous step
    assert step(80.0) == 0.0
