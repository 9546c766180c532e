"""The curvature preview: the road's curvature just ahead of the car, after the other values."""

from __future__ import annotations

import numpy as np
import pytest

from tests.sim.roads import bends_road
from workers.sim import BatchedDrivingEnv, DrivingEnv
from workers.sim.layouts import Layout
from workers.sim.lookahead import LOOKAHEAD_SIZE
from workers.sim.observation import STATE_SIZE, state_bounds, state_names, state_size
from workers.sim.pooled import PooledDrivingEnv, Road
from workers.sim.preview import PREVIEW_NAMES, PREVIEW_SIZE, curvature_preview
from workers.sim.track import Track


@pytest.fixture(scope="module")
def road() -> Track:
    return bends_road()


def test_the_preview_samples_the_curvature_ahead_scaled_and_signed(road: Track) -> None:
    out = curvature_preview(road, np.array([3300.0, 3700.0, 2300.0, 4000.0]))
    # From 3300: 3300 and 3350 straight, 3400-3550 in the left 200 m arc (90/200).
    np.testing.assert_allclose(out[0], [0.0, 0.0, 0.45, 0.45, 0.45, 0.45])
    # From 3700: the left arc to 3810, then the right 300 m one (-90/300).
    np.testing.assert_allclose(out[1], [0.45, 0.45, 0.45, -0.3, -0.3, -0.3])
    # In the 60 m bend (90/60 = 1.5) the value is clipped to 1.
    np.testing.assert_allclose(out[2], [1.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(out[3], np.zeros(PREVIEW_SIZE))
    # Near the end of the lap it reads the start of the next one (straight from 0 m).
    end = road.length_m - 60.0
    np.testing.assert_allclose(curvature_preview(road, np.array([end]))[0, 2:], np.zeros(4))
    assert curvature_preview(road, np.array([end]))[0, 0] == pytest.approx(0.45)


def test_the_state_appends_the_preview_last() -> None:
    assert state_size(False, True) == STATE_SIZE + PREVIEW_SIZE == 316
    assert state_size(True, True) == STATE_SIZE + LOOKAHEAD_SIZE + PREVIEW_SIZE == 323
    for ahead in (False, True):
        names = state_names(ahead, True)
        low, high = state_bounds(ahead, True)
        assert len(names) == len(set(names)) == len(low) == len(high) == state_size(ahead, True)
        assert tuple(names[-PREVIEW_SIZE:]) == PREVIEW_NAMES
    assert state_names() == state_names(False, False)[:STATE_SIZE]


def test_the_env_reads_the_preview_where_the_car_is(road: Track) -> None:
    empty = Layout("none", None, road, [])
    start = {"station_m": 3300.0, "track_position_m": 3.0, "speed_kmh": 60.0}
    plain = DrivingEnv(road, empty)
    both = DrivingEnv(road, empty, lookahead_features=True, curvature_preview=True)
    o_plain, _ = plain.reset(seed=0, options=start)
    o_both, _ = both.reset(seed=0, options=start)
    assert both.observation_space.shape == o_both.shape == (323,)
    assert both.observation_space.contains(o_both)
    np.testing.assert_array_equal(o_both[:STATE_SIZE], o_plain)
    np.testing.assert_allclose(o_both[-PREVIEW_SIZE:], [0, 0, 0.45, 0.45, 0.45, 0.45], atol=1e-6)
    # 300 m past the car (the look-ahead's first sample) is in the left arc too.
    assert o_both[STATE_SIZE] == pytest.approx(0.45)
    # Stepping keeps it current: 6 s at about 60 km/h bring the arc within 50 m.
    for _ in range(60):
        o_next, *_ = both.step(np.array([0.0, 0.3]))
    assert o_next[-PREVIEW_SIZE + 1] == pytest.approx(0.45)


def test_batched_and_pooled_envs_follow_the_option() -> None:
    env = BatchedDrivingEnv(3, curvature_preview=True)
    obs, _ = env.reset(seed=0, options={"random_start": True})
    assert obs.shape == (3, 316) == (3, *env.single_observation_space.shape)
    roads = [Road("paper", "paper17"), Road("gen314", "gaussian", 1)]
    pool = PooledDrivingEnv(2, roads, curvature_preview=True)
    obs, _ = pool.reset(seed=0, options={"road": np.array([1, 0]), "station_m": 520.0})
    assert obs.shape == (2, 316) == (2, *pool.single_observation_space.shape)
    alone = BatchedDrivingEnv(1, "gen314", "gaussian", 1, curvature_preview=True)
    one, _ = alone.reset(seed=0, options={"station_m": 520.0})
    np.testing.assert_array_equal(obs[0], one[0])
    # gen314's first bend (120 m radius) begins at 566 m: within 50 m of the car, not at it.
    assert obs[0, -PREVIEW_SIZE] == 0.0 and obs[0, -PREVIEW_SIZE + 1] == pytest.approx(0.75)
    obs, *_ = pool.step(np.zeros((2, 2)))
    assert obs.shape == (2, 316)
