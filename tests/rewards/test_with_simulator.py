"""The reward plugged into the real simulator: per-episode draws, named terms in info."""

from __future__ import annotations

import numpy as np

import workers.sim as sim
from workers.rewards import DrivingReward, ReferencePaths, RewardConfig


def test_stochastic_reward_in_the_batched_env() -> None:
    length = sim.get_track("paper").length_m
    g = round(length)
    k = 50
    d = np.tile(np.linspace(2.0, 4.0, k)[:, None], (1, g))  # path j: D_h constant
    v = np.full((k, g), 70.0)
    reward = DrivingReward(ReferencePaths(length / g, d, v, length), RewardConfig("stochastic"))
    env = sim.BatchedDrivingEnv(6, reward_fn=reward, autoreset_mode="disabled")
    env.reset(seed=0, options={"speed_kmh": 70.0})
    ids = reward.path_ids[:6].copy()
    assert len(set(ids.tolist())) > 1  # the env drew a path per car at reset
    _, r, _term, _, info = env.step(np.zeros((6, 2)))
    terms = info["reward_terms"]
    assert set(terms) >= {"speed_match", "track_position_match", "termination"}
    np.testing.assert_allclose(sum(terms.values()), r)
    # car i starts at D = +3: the D term is −20·|D_h(path) − D_a|
    expected = -20.0 * np.abs(d[ids, 0] - info["D"])
    np.testing.assert_allclose(terms["track_position_match"], expected, rtol=1e-6)
    # a new episode redraws (with the car's own seeded generator)
    env.reset(options={"reset_mask": np.array([True] + [False] * 5), "speed_kmh": 70.0})
    np.testing.assert_array_equal(reward.path_ids[1:6], ids[1:])
