"""track_position_in_band: the track-position error in units of the expert's σ of D."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from workers.errors import UserError
from workers.rewards import DrivingReward, HumanReference, ReferencePaths, RewardConfig
from workers.rewards.config import BAND_POSITION_WEIGHT_PER_SIGMA, preset_weights
from workers.rewards.terms import BAND_SIGMA_FLOOR_M, TermInputs, track_position_in_band

LAP_M = 100.0


def _reference(std: np.ndarray) -> HumanReference:
    """Mean D 0, speed 90 km/h, σ of D `std` on a 1 m grid; two sample paths at ±0.5 m."""
    g = std.size
    return HumanReference(
        grid_step_m=1.0,
        track_length_m=LAP_M,
        D_mean=np.zeros(g),
        D_std=std,
        V_mean=np.full(g, 90.0),
        V_std=np.full(g, 2.0),
        D_samples=np.stack([np.full(g, 0.5), np.full(g, -0.5)]),
        V_samples=np.full((2, g), 90.0),
    )


def _batch(station_m: list[float], d_m: list[float]) -> SimpleNamespace:
    n = len(station_m)
    return SimpleNamespace(
        station_m=np.array(station_m),
        station_in_lap_m=np.array(station_m),
        track_position_m=np.array(d_m),
        speed_kmh=np.full(n, 90.0),
        steering=np.zeros(n),
        prev_steering=np.zeros(n),
        torque=np.full(n, 0.3),
        prev_torque=np.full(n, 0.3),
        terminated=np.zeros(n, dtype=bool),
    )


def test_the_same_error_costs_more_where_the_expert_is_steady() -> None:
    """σ 0.1 m on a settled lane, 1 m in a lane change: 0.3 m off is 3 σ there, 0.3 σ here;
    a σ under the floor counts as the floor."""
    z = np.zeros(4)
    x = TermInputs(z + 90, np.array([0.3, 0.3, -0.2, 0.3]), z, z, z, z, z + 90, z,
                   ref_track_position_std_m=np.array([0.1, 1.0, 0.1, 0.01]))  # fmt: skip
    np.testing.assert_allclose(
        track_position_in_band(x), [-3.0, -0.3, -2.0, -0.3 / BAND_SIGMA_FLOOR_M]
    )
    with pytest.raises(UserError, match="σ of D"):
        track_position_in_band(TermInputs(z, z, z, z, z, z, z, z))


def test_the_reward_reads_the_sigma_at_the_cars_station() -> None:
    """σ rises linearly from 0.1 m at station 0 to 1.09 m at station 99; at 50 m it is
    0.6 m. The term enters with its weight, beside the per-metre term."""
    std = np.linspace(0.1, 1.09, 100)
    ref = _reference(std)
    weights = {"track_position_match": 20.0, "track_position_in_band": 2.4}
    reward = DrivingReward(ref.paths("deterministic"), RewardConfig(weights=weights))
    total, terms = reward(_batch([0.0, 50.0, 50.5], [0.3, 0.3, -0.3]))
    sigma = np.array([0.1, 0.6, 0.605])
    np.testing.assert_allclose(terms["track_position_in_band"], -2.4 * 0.3 / sigma)
    np.testing.assert_allclose(terms["track_position_match"], [-6.0, -6.0, -6.0])
    np.testing.assert_allclose(total, -6.0 - 2.4 * 0.3 / sigma)


def test_stochastic_errors_are_measured_from_the_cars_path_in_the_experts_sigma() -> None:
    ref = _reference(np.full(100, 0.25))
    reward = DrivingReward(ref.paths("stochastic"),
                           RewardConfig("stochastic", {"track_position_in_band": 1.0}))  # fmt: skip
    reward.reset(np.array([0, 1]), np.random.default_rng(0))
    reward._path_ids[:] = [0, 1]  # paths at +0.5 m and -0.5 m
    _, terms = reward(_batch([10.0, 10.0], [0.5, 0.0]))
    np.testing.assert_allclose(terms["track_position_in_band"], [0.0, -0.5 / 0.25])


def test_paths_without_sigma_are_refused_only_when_the_term_is_weighted() -> None:
    bare = ReferencePaths(1.0, np.zeros((1, 100)), np.full((1, 100), 90.0), LAP_M)
    DrivingReward(bare, RewardConfig.from_preset("shaped"))(_batch([5.0], [0.1]))
    with pytest.raises(UserError, match=r"HumanReference\.paths"):
        DrivingReward(bare, RewardConfig.from_preset("banded"))(_batch([5.0], [0.1]))
    with pytest.raises(UserError, match="one σ per grid point"):
        ReferencePaths(1.0, np.zeros((1, 100)), np.zeros((1, 100)), LAP_M, np.ones(99))


def test_sigma_survives_a_saved_reference(tmp_path) -> None:
    std = np.linspace(0.1, 1.0, 100)
    _reference(std).save(tmp_path / "r.npz")
    paths = HumanReference.load(tmp_path / "r.npz").paths("stochastic")
    np.testing.assert_allclose(paths.D_std, std)
    np.testing.assert_allclose(paths.D_std_at(np.array([0.0, 99.0, 199.0])), [0.1, 1.0, 1.0])


def test_banded_preset_is_shaped_plus_the_band_term() -> None:
    cfg = RewardConfig.from_preset("banded", "stochastic")
    assert cfg.weights == {
        **preset_weights("shaped"),
        "track_position_in_band": BAND_POSITION_WEIGHT_PER_SIGMA,
    }
    assert cfg.preset() == "banded"
    # weighs a metre on a settled lane (σ 0.12 m) as c1 does
    assert pytest.approx(20.0) == BAND_POSITION_WEIGHT_PER_SIGMA / 0.12
