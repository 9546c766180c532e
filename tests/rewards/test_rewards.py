"""The paper's reward terms against hand-computed values."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from workers.rewards import DrivingReward, HumanReference, ReferencePaths, RewardConfig


@dataclass
class Batch:
    station_m: np.ndarray
    station_in_lap_m: np.ndarray
    track_position_m: np.ndarray
    speed_kmh: np.ndarray
    steering: np.ndarray
    torque: np.ndarray
    prev_steering: np.ndarray
    prev_torque: np.ndarray
    terminated: np.ndarray


def _batch(**kw: list[float] | list[bool]) -> Batch:
    arrays = {k: np.asarray(v) for k, v in kw.items()}
    arrays.setdefault("station_in_lap_m", arrays["station_m"])
    return Batch(**arrays)


def _ramp_reference(k: int = 1) -> ReferencePaths:
    # D_h(s) = 0.01 s (m), V_h(s) = 50 + 0.1 s (km/h) on a 100 m lap, 1 m grid; path j adds j.
    s = np.arange(100.0)
    d = np.stack([0.01 * s + j for j in range(k)])
    v = np.stack([50.0 + 0.1 * s + j for j in range(k)])
    return ReferencePaths(1.0, d, v, 100.0)


def test_terms_match_hand_computed_values() -> None:
    reward = DrivingReward(_ramp_reference(), RewardConfig(mode="deterministic"))
    reward.reset(np.arange(2), np.random.default_rng(0))
    b = _batch(
        station_m=[10.0, 50.5],
        track_position_m=[2.0, -1.0],
        speed_kmh=[60.0, 40.0],
        steering=[0.2, -0.1],
        torque=[0.5, 0.0],
        prev_steering=[0.1, -0.1],
        prev_torque=[0.3, 0.4],
        terminated=[False, False],
    )
    total, terms = reward(b)
    # car 0 at s = 10: V_h = 51, D_h = 0.1
    #   speed: 51 - |51 - 60| = 42; D: -20 |0.1 - 2| = -38; ψ: -100 · 0.1; τ: -10 · 0.2
    # car 1 at s = 50.5 (interpolated): V_h = 55.05, D_h = 0.505
    #   speed: 55.05 - 15.05 = 40; D: -20 · 1.505 = -30.1; ψ: 0; τ: -10 · 0.4 = -4
    np.testing.assert_allclose(terms["speed_match"], [42.0, 40.0])
    np.testing.assert_allclose(terms["track_position_match"], [-38.0, -30.1])
    np.testing.assert_allclose(terms["steering_smoothness"], [-10.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(terms["torque_smoothness"], [-2.0, -4.0])
    np.testing.assert_allclose(terms["termination"], [0.0, 0.0])
    np.testing.assert_allclose(total, [42 - 38 - 10 - 2, 40 - 30.1 - 4])


def test_speed_term_is_negative_above_twice_the_human_speed() -> None:
    reward = DrivingReward(_ramp_reference(), RewardConfig(mode="deterministic"))
    zeros = [0.0]
    b = _batch(
        station_m=[0.0], track_position_m=[0.0], speed_kmh=[101.0], steering=zeros,
        torque=zeros, prev_steering=zeros, prev_torque=zeros, terminated=[False],
    )  # fmt: skip
    total, terms = reward(b)
    assert terms["speed_match"][0] == pytest.approx(50.0 - 51.0)
    assert total[0] == pytest.approx(-1.0)


def test_termination_replaces_the_terms_by_minus_100() -> None:
    b = _batch(
        station_m=[10.0, 10.0], track_position_m=[2.0, 2.0], speed_kmh=[60.0, 60.0],
        steering=[0.2, 0.2], torque=[0.5, 0.5], prev_steering=[0.1, 0.1],
        prev_torque=[0.3, 0.3], terminated=[True, False],
    )  # fmt: skip
    total, terms = DrivingReward(_ramp_reference(), RewardConfig(mode="deterministic"))(b)
    assert total[0] == -100.0 and terms["termination"][0] == -100.0
    assert terms["speed_match"][0] == 0.0
    assert total[1] == pytest.approx(-8.0)
    added = RewardConfig(mode="deterministic", termination_replaces=False)
    total2, _ = DrivingReward(_ramp_reference(), added)(b)
    assert total2[0] == pytest.approx(-100.0 - 8.0)
    # named terms always sum to the total
    np.testing.assert_allclose(sum(terms.values()), total)


def test_weights_come_from_the_config_and_unknown_terms_are_refused() -> None:
    cfg = RewardConfig(mode="deterministic", weights={"track_position_match": 5.0})
    b = _batch(
        station_m=[10.0], track_position_m=[2.1], speed_kmh=[60.0], steering=[1.0],
        torque=[1.0], prev_steering=[0.0], prev_torque=[0.0], terminated=[False],
    )  # fmt: skip
    total, terms = DrivingReward(_ramp_reference(), cfg)(b)
    assert set(terms) == {"track_position_match", "termination"}
    assert total[0] == pytest.approx(-10.0)
    with pytest.raises(ValueError, match="known terms"):
        RewardConfig(weights={"comfort": 1.0})


def test_stochastic_reward_draws_one_path_per_episode() -> None:
    ref = _ramp_reference(k=100)
    reward = DrivingReward(ref, RewardConfig(mode="stochastic"))
    rng = np.random.default_rng(3)
    reward.reset(np.arange(8), rng)
    first = reward.path_ids.copy()
    assert len(set(first.tolist())) > 1  # cars follow different paths
    b = _batch(
        station_m=np.full(8, 20.0), track_position_m=np.zeros(8), speed_kmh=np.full(8, 52.0),
        steering=np.zeros(8), torque=np.zeros(8), prev_steering=np.zeros(8),
        prev_torque=np.zeros(8), terminated=np.zeros(8, bool),
    )  # fmt: skip
    _, terms = reward(b)
    # V_h = 52 + j: speed term 52 + j - j = 52; D_h = 0.2 + j: -20 (0.2 + j)
    np.testing.assert_allclose(terms["speed_match"], 52.0)
    np.testing.assert_allclose(terms["track_position_match"], -20.0 * (0.2 + first))
    # the path is fixed within an episode and redrawn for the cars that reset
    reward(b)
    np.testing.assert_array_equal(reward.path_ids, first)
    reward.reset(np.array([0, 1]), rng)
    np.testing.assert_array_equal(reward.path_ids[2:], first[2:])
    draws = []
    for _ in range(200):
        reward.reset(np.array([0]), rng)
        draws.append(int(reward.path_ids[0]))
    assert len(set(draws)) > 80  # uniform over the 100 paths


def test_deterministic_reward_refuses_many_paths() -> None:
    with pytest.raises(ValueError, match="GP means"):
        DrivingReward(_ramp_reference(k=3), RewardConfig(mode="deterministic"))


def test_reference_is_periodic_over_the_lap() -> None:
    ref = ReferencePaths(1.0, np.arange(10.0)[None, :], np.zeros((1, 10)), 10.0)
    d, _ = ref.at(np.zeros(4, int), np.array([9.5, 10.0, 20.25, -0.5]))
    # 9.5 lies between the last point (9) and the lap end, which wraps to the first (0)
    np.testing.assert_allclose(d, [4.5, 0.0, 0.25, 4.5])


def test_human_reference_round_trip_and_modes(tmp_path) -> None:
    g = 50
    ref = HumanReference(
        grid_step_m=1.0, track_length_m=50.0,
        D_mean=np.full(g, 3.0), D_std=np.full(g, 0.2),
        V_mean=np.full(g, 70.0), V_std=np.full(g, 2.0),
        D_samples=np.random.default_rng(0).normal(3.0, 0.2, (100, g)),
        V_samples=np.random.default_rng(1).normal(70.0, 2.0, (100, g)),
    )  # fmt: skip
    ref.save(tmp_path / "h.npz")
    back = HumanReference.load(tmp_path / "h.npz")
    np.testing.assert_array_equal(back.D_samples, ref.D_samples)
    assert back.paths("deterministic").n_paths == 1
    assert back.paths("stochastic").n_paths == 100
    band = back.band_at(np.array([3.3]))
    assert band["V_mean"][0] == pytest.approx(70.0) and band["D_std"][0] == pytest.approx(0.2)


class _FakeArcGP:
    def __init__(self, mean: np.ndarray) -> None:
        self.grid_s_m_ = np.arange(mean.size, dtype=float)
        self.mean_ = mean
        self.std_ = np.full(mean.size, 0.5)

    def sample_paths(self, n: int = 100, seed: int = 0) -> np.ndarray:
        return np.random.default_rng(seed).normal(self.mean_, self.std_, (n, self.mean_.size))


class _FakeDriverGP:
    def __init__(self) -> None:
        self.D_ = _FakeArcGP(np.full(30, 3.0))
        self.V_ = _FakeArcGP(np.full(30, 80.0))


def test_from_driver_gp_adapter() -> None:
    from workers.rewards import from_driver_gp

    det = from_driver_gp(_FakeDriverGP(), "deterministic")
    assert det.n_paths == 1 and det.track_length_m == 30.0
    sto = from_driver_gp(_FakeDriverGP(), "stochastic", n_samples=100)
    assert sto.D.shape == (100, 30)
