import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import workers.sim
from workers.sim import DrivingEnv

from .drivers import keep_lane


def test_registered_and_passes_check_env():
    env = gym.make(workers.sim.ENV_ID, track="gen314", layout="gaussian", layout_seed=4)
    assert env.unwrapped.track.name == "gen314"
    assert env.observation_space.shape == (310,)
    check_env(env.unwrapped, skip_render_check=True)


def test_state_layout_and_scaling():
    env = DrivingEnv()
    obs, _info = env.reset(options={"station_m": 200.0, "track_position_m": 3.0, "speed_kmh": 50})
    assert obs.dtype == np.float32 and obs.shape == (310,)
    assert obs[2] == pytest.approx(0.5)  # speed / 100 km/h
    assert obs[4] == pytest.approx(0.5)  # D / 6
    assert obs[5] == pytest.approx(0.0, abs=1e-6)  # (D - 3) / 9
    assert obs[6] == pytest.approx(6 / 9)  # (D + 3) / 9
    assert obs[7] == pytest.approx(100 / 300, abs=1e-6)  # barricade 100 m ahead, right lane
    assert np.array_equal(obs[:11], obs[11:22])  # previous = current at the start
    obs2, *_ = env.step([0.5, 1.0])
    assert obs2[0] == pytest.approx(0.5) and obs2[1] == pytest.approx(1.0)
    assert np.array_equal(obs2[11:22], obs[:11])


def run(env, seed, n, options=None, driver=keep_lane):
    obs, info = env.reset(seed=seed, options=options)
    out = [obs]
    for _ in range(n):
        obs, _r, term, trunc, info = env.step(driver(info)[()])
        out.append(obs)
        if term or trunc:
            break
    return np.array(out), info


def test_deterministic_for_a_seed():
    a, _ = run(DrivingEnv(), 3, 200, {"random_start": True})
    b, _ = run(DrivingEnv(), 3, 200, {"random_start": True})
    c, _ = run(DrivingEnv(), 4, 200, {"random_start": True})
    assert np.array_equal(a, b)
    assert not np.array_equal(a[0], c[0])


def test_collision_ends_the_episode():
    env = DrivingEnv()
    _, info = run(env, 0, 500, {"station_m": 200.0, "speed_kmh": 60})
    assert info["end_reason"] == "collision"
    assert 295 < info["s"] < 300


def test_off_road():
    env = DrivingEnv(layout="none")
    _, info = run(env, 0, 100, {"speed_kmh": 60}, lambda i: np.array([-0.6, 0.0]))
    assert info["end_reason"] == "off_road" and info["D"] > 6


def test_too_slow():
    env = DrivingEnv(layout="none")
    _, info = run(env, 0, 100, {"speed_kmh": 30}, lambda i: np.array([0.0, -1.0]))
    assert info["end_reason"] == "too_slow" and info["V"] < 5


def test_wrong_way():
    env = DrivingEnv(layout="none")
    opts = {"speed_kmh": 8, "track_position_m": -4.5, "heading_rad": -1.45}
    _, info = run(env, 0, 50, opts, lambda i: np.array([-1.0, 0.3]))
    assert info["end_reason"] == "wrong_way"


def test_two_rounds_truncate():
    env = DrivingEnv(track="gen314", layout="none")
    _, info = env.reset(options={"station_m": 1000.0, "speed_kmh": 50})
    steps = 0
    while True:
        k = env.track.curvature(info["station_in_lap"] + 10)
        _obs, _, term, trunc, info = env.step(keep_lane(info, curvature=k, torque=0.15)[()])
        steps += 1
        if term or trunc:
            break
    assert trunc and not term and info["end_reason"] == "rounds_completed"
    assert info["rounds_completed"] == 2 and info["lap"] == 2
    assert info["s"] == pytest.approx(1000.0 + 2 * env.track.length_m, abs=3.0)


def test_pluggable_reward_sees_the_step():
    seen = {}

    class Reward:
        def reset(self, env_ids, rng):
            seen["reset"] = list(env_ids)

        def __call__(self, batch):
            seen["batch"] = batch
            speed = batch.speed_kmh / 10
            return speed, {"speed": speed}

    env = DrivingEnv(reward_fn=Reward())
    env.reset(options={"speed_kmh": 50})
    _, r, _, _, info = env.step([0.2, 0.0])
    assert seen["reset"] == [0]
    assert seen["batch"].steering[0] == pytest.approx(0.2)
    assert seen["batch"].prev_steering[0] == 0.0
    assert r == pytest.approx(info["V"] / 10) and info["reward_terms"]["speed"] == r
    assert DrivingEnv().reset()[0] is not None
    env2 = DrivingEnv()
    env2.reset()
    assert env2.step([0.0, 0.0])[1] == 0.0  # no reward function: zero


def test_out_of_range_actions_are_clipped():
    a, b = DrivingEnv(), DrivingEnv()
    a.reset()
    b.reset()
    oa, *_ = a.step([5.0, -3.0])
    ob, *_ = b.step([1.0, -1.0])
    assert np.array_equal(oa, ob)


@pytest.mark.parametrize(
    "action, match",
    [([0.0], r"shape \(2,\)"), ([[0.0, 0.0]], r"shape \(2,\)"), ([np.nan, 0.0], "finite"),
     ("left", "numbers")],
)  # fmt: skip
def test_malformed_actions_are_refused(action, match):
    env = DrivingEnv()
    env.reset()
    with pytest.raises(ValueError, match=match):
        env.step(action)


@pytest.mark.parametrize(
    "options, match",
    [
        ({"track_position_m": 7.0}, "off the road"),
        ({"speed_kmh": 2.0}, "speed_kmh"),
        ({"station_m": 300.0, "track_position_m": 3.0}, "inside an obstacle"),
        ({"heading_rad": 2.0}, "heading"),
        ({"station": 3.0}, "unknown reset option"),
    ],
)
def test_bad_start_states_are_refused(options, match):
    env = DrivingEnv()
    with pytest.raises(ValueError, match=match):
        env.reset(options=options)


def test_unknown_names_list_the_choices():
    with pytest.raises(ValueError, match="paper, gen314"):
        DrivingEnv(track="monza")
    with pytest.raises(ValueError, match="paper17, alternating"):
        DrivingEnv(layout="random")


def test_step_after_the_end_asks_for_reset():
    env = DrivingEnv()
    with pytest.raises(RuntimeError, match="reset"):
        env.step([0.0, 0.0])
