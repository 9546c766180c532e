"""Evaluation measures: the band fraction, speed bias, rounds and ends."""

from __future__ import annotations

import numpy as np
import pytest

from tests.rl.fake_env import LAP_M, FakeBatchedEnv, toy_reference
from workers.pipeline.evaluation import band_measures, evaluate_policy
from workers.rewards import DrivingReward, RewardConfig
from workers.rl.evaluate import round_ids
from workers.rl.networks import MDNActorCritic


def _band(d: float = 3.0, v: float = 50.0, g: int = 100) -> dict:
    full = np.full
    return {"grid_step_m": LAP_M / g, "track_length_m": LAP_M, "D_mean": full(g, d),
            "D_std": full(g, 1.0), "V_mean": full(g, v), "V_std": full(g, 2.0)}  # fmt: skip


def test_band_measures_by_hand() -> None:
    s = np.array([0.0, 10.0, 20.0, 30.0])
    d = np.array([3.0, 5.0, 5.6, 0.0])  # |ΔD| ≤ 2.576: in, in, out, out
    v = np.array([50.0, 54.0, 56.0, 40.0])  # |ΔV| ≤ 5.152: in, in, out, out
    m = band_measures(s, d, v, _band())
    assert m["D_in_band"] == 0.5 and m["V_in_band"] == 0.5
    assert m["speed_bias_kmh"] == pytest.approx((0 + 4 + 6 - 10) / 4)
    assert m["D_mae_m"] == pytest.approx((0 + 2 + 2.6 + 3) / 4)


def test_round_ids_split_at_the_lap_seam_and_attempts() -> None:
    trace = {"station_in_lap": np.array([1.0, 50.0, 99.0, 2.0, 60.0, 5.0, 9.0])}
    attempt = np.array([0, 0, 0, 0, 0, 1, 1])
    np.testing.assert_array_equal(round_ids(trace, attempt), [0, 0, 0, 1, 1, 2, 2])


def test_deterministic_drive_counts_rounds() -> None:
    import torch

    torch.manual_seed(0)
    policy = MDNActorCritic(hidden_sizes=(16, 16))
    with torch.no_grad():  # drive straight at constant speed: steering 0, torque 0
        policy.actor[-1].weight.zero_()
        policy.actor[-1].bias.zero_()
    env = FakeBatchedEnv(1, DrivingReward(toy_reference(), RewardConfig("deterministic")), 3)
    res = evaluate_policy(policy, env, _band(), rounds=3, mode="deterministic", fit_gp=False)
    assert res.rounds_completed == 3 and res.collisions == 0
    assert res.end_reasons == {"rounds_completed": 1}
    assert res.D_in_band == 1.0 and res.speed_bias_kmh == pytest.approx(0.0)
    assert np.unique(round_ids(res.trace, res.attempt)).size == 3
