"""The look-ahead features: road data past the sensor range, and the state size they make."""

from __future__ import annotations

import numpy as np
import pytest

from tests.sim.roads import bends_road
from workers.sim import BatchedDrivingEnv, DrivingEnv
from workers.sim.layouts import LEFT, RIGHT, Layout, Obstacle
from workers.sim.lookahead import LOOKAHEAD_SIZE, lookahead_features
from workers.sim.observation import OBS_SIZE, STATE_SIZE, state_size
from workers.sim.pooled import PooledDrivingEnv, Road
from workers.sim.track import Track

CAR_STATION_M = 3300.0  # on the 1000 m straight of the test road


@pytest.fixture(scope="module")
def road() -> Track:
    return bends_road()


@pytest.fixture(scope="module")
def layout(road: Track) -> Layout:
    s = CAR_STATION_M
    return Layout("test", None, road, [
        Obstacle(s + 150.0, LEFT),  # inside the 300 m sensor: the in-range features see it
        Obstacle(s + 300.0 + 200.0, RIGHT),  # 200 m past the sensor range
        Obstacle(s + 300.0 + 350.0, LEFT),  # past the 300 m the look-ahead covers
    ])  # fmt: skip


def test_curvature_ahead_is_sampled_past_the_range_scaled_and_signed(road: Track) -> None:
    # Samples at 3600, 3675, 3750 (left 200 m: 90/200), 3825, 3900 (right 300 m: -90/300).
    out = lookahead_features(road, np.zeros(0), np.zeros(0), np.array([CAR_STATION_M]), 300.0)
    np.testing.assert_allclose(out[0, :5], [0.45, 0.45, 0.45, -0.3, -0.3])
    # From 1950 m: 2250 straight, 2325 in the 60 m bend (90/60 = 1.5, clipped to 1), straights.
    out = lookahead_features(road, np.zeros(0), np.zeros(0), np.array([1950.0]), 300.0)
    np.testing.assert_allclose(out[0, :5], [0.0, 1.0, 0.0, 0.0, 0.0])
    # A longer sensor moves the samples: from 3300 with 500 m they start at 3800.
    out = lookahead_features(road, np.zeros(0), np.zeros(0), np.array([CAR_STATION_M]), 500.0)
    np.testing.assert_allclose(out[0, :5], [0.45, -0.3, -0.3, 0.0, 0.0])


def test_next_barricade_beyond_the_sensor_per_lane(road: Track, layout: Layout) -> None:
    st, pos = layout.stations_m, layout.track_positions_m
    out = lookahead_features(road, st, pos, np.array([CAR_STATION_M]), 300.0)
    assert out[0, 5] == pytest.approx(200.0 / 300.0)  # right lane, 200 m past the range
    assert out[0, 6] == 1.0  # the left one within range is not "beyond", the next is too far
    # 100 m further on, the left one past the range comes within the 300 m look-ahead.
    out = lookahead_features(road, st, pos, np.array([CAR_STATION_M + 100.0]), 300.0)
    assert out[0, 5] == pytest.approx(100.0 / 300.0)
    assert out[0, 6] == pytest.approx(250.0 / 300.0)
    # With a 600 m sensor the right one is in range: nothing beyond in that lane.
    out = lookahead_features(road, st, pos, np.array([CAR_STATION_M]), 600.0)
    assert out[0, 5] == 1.0 and out[0, 6] == pytest.approx(50.0 / 300.0)
    # No barricades at all: capped values.
    out = lookahead_features(road, np.zeros(0), np.zeros(0), np.array([0.0, 10.0]), 300.0)
    np.testing.assert_array_equal(out[:, 5:], np.ones((2, 2)))


def test_the_env_appends_the_features_after_the_310_values(road: Track, layout: Layout) -> None:
    start = {"station_m": CAR_STATION_M, "track_position_m": 3.0, "speed_kmh": 60.0}
    plain = DrivingEnv(road, layout)
    ahead = DrivingEnv(road, layout, lookahead_features=True)
    o_plain, _ = plain.reset(seed=0, options=start)
    o_ahead, _ = ahead.reset(seed=0, options=start)
    assert plain.observation_space.shape == o_plain.shape == (STATE_SIZE,) == (310,)
    assert ahead.observation_space.shape == o_ahead.shape == (317,) == (state_size(True),)
    assert ahead.observation_space.contains(o_ahead)
    np.testing.assert_array_equal(o_ahead[:STATE_SIZE], o_plain)
    extra = o_ahead[STATE_SIZE:]
    assert len(extra) == LOOKAHEAD_SIZE
    np.testing.assert_allclose(extra, [0.45, 0.45, 0.45, -0.3, -0.3, 200 / 300, 1.0], atol=1e-3)
    assert o_ahead[OBS_SIZE - 3] == pytest.approx(150.0 / 300.0, abs=1e-3)  # front-left, in range
    # Stepping keeps them up to date (the car moved a few metres along the straight).
    o_next, *_ = ahead.step(np.array([0.0, 0.3]))
    assert o_next.shape == (317,) and o_next[STATE_SIZE + 5] < extra[5]


def test_batched_and_pooled_envs_follow_the_option() -> None:
    for flag, size in ((False, 310), (True, 317)):
        env = BatchedDrivingEnv(3, lookahead_features=flag)
        obs, _ = env.reset(seed=0, options={"random_start": True})
        assert obs.shape == (3, size) and env.single_observation_space.shape == (size,)
        obs, *_ = env.step(np.zeros((3, 2)))
        assert obs.shape == (3, size)
        roads = [Road("paper", "paper17"), Road("gen314", "gaussian", 1)]
        pool = PooledDrivingEnv(2, roads, lookahead_features=flag)
        obs, _ = pool.reset(seed=0, options={"road": np.array([0, 1])})
        assert obs.shape == (2, size) and pool.single_observation_space.shape == (size,)
        obs, *_ = pool.step(np.zeros((2, 2)))
        assert obs.shape == (2, size)
    # A car on a pooled road reads the same look-ahead as one alone on that road.
    alone = BatchedDrivingEnv(1, "gen314", "gaussian", 1, lookahead_features=True)
    one, _ = alone.reset(seed=0, options={"station_m": 500.0})
    both, _ = pool.reset(seed=0, options={"road": np.array([1, 0]), "station_m": 500.0})
    np.testing.assert_array_equal(both[0, STATE_SIZE:], one[0, STATE_SIZE:])
