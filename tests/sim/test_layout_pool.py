"""The per-episode road pool: each reset draws a road, seeded; a car on a pooled road is
the same car as on that road alone; each road's reward is its own."""

import numpy as np
import pytest

from workers.sim import BatchedDrivingEnv
from workers.sim.pooled import PooledDrivingEnv, Road

from .drivers import keep_lane

ROADS = [
    Road("paper", "paper17"),
    Road("paper", "gaussian", 3),
    Road("gen314", "alternating", 5),
    Road("gen314", "clusters", 7),
]
N = 8
OPTS = {"random_start": True}


class RoadReward:
    """Reward = the road's number, so a step shows which road's reward a car got."""

    def __init__(self, value: float) -> None:
        self.value = value

    def reset(self, env_ids, rng):
        pass

    def __call__(self, batch):
        r = np.full(np.shape(batch.station_m), self.value)
        return r, {"road_value": r}


def _draws(seed: int, episodes: int = 6) -> list[list[int]]:
    env = PooledDrivingEnv(N, ROADS, autoreset_mode="disabled")
    out = []
    for k in range(episodes):
        # Reseeded only once, as a training does: later resets continue each car's generator.
        _, info = env.reset(seed=seed if k == 0 else None, options=OPTS)
        out.append(info["road"].tolist())
    return out


def test_episodes_draw_different_roads_reproducibly():
    a, b, c = _draws(1), _draws(1), _draws(2)
    assert a == b  # seeded: the same roads in the same order
    assert a != c  # another seed, other draws
    drawn = {r for episode in a for r in episode}
    assert len(drawn) >= 3  # 48 draws over 4 roads: most roads appear
    per_car = [{episode[i] for episode in a} for i in range(N)]
    assert any(len(s) > 1 for s in per_car)  # a car changes road between episodes


def test_layouts_follow_the_drawn_road():
    env = PooledDrivingEnv(N, ROADS, autoreset_mode="disabled")
    _, info = env.reset(seed=0, options={"road": np.arange(N) % 4})
    for i in range(N):
        road = ROADS[i % 4]
        core = env.core_of(int(info["road"][i]))
        assert (core.track.name, core.layout.name, core.layout.seed) == (
            road.track, road.layout, road.layout_seed
        )  # fmt: skip
    # The gen314 cores drive a 3.14 km lap, paper ones 4.7 km.
    assert env.core_of(2).track.length_m < env.core_of(0).track.length_m - 1000


def test_a_pooled_car_drives_exactly_as_on_its_road_alone():
    pooled = PooledDrivingEnv(N, ROADS, autoreset_mode="disabled")
    roads = np.array([2, 0, 2, 1, 3, 3, 0, 2])
    obs_p, info_p = pooled.reset(seed=4, options={**OPTS, "road": roads})
    singles = {}
    for r in np.unique(roads):
        road = ROADS[int(r)]
        # Its cars that the pooled env puts elsewhere may end: they restart, unwatched.
        env = BatchedDrivingEnv(N, road.track, road.layout, road.layout_seed,
                                autoreset_mode="same_step", autoreset_options=OPTS)  # fmt: skip
        obs, info = env.reset(seed=4, options=OPTS)
        singles[int(r)] = (env, obs, info)
    for i, r in enumerate(roads):
        assert np.array_equal(obs_p[i], singles[int(r)][1][i])
    for _ in range(150):
        acts = keep_lane(info_p, torque=0.4)
        obs_p, rew_p, term_p, trunc_p, info_p = pooled.step(acts)
        stepped = {}
        for r, (env, _, info) in singles.items():
            obs, rew, term, trunc, info = env.step(keep_lane(info, torque=0.4))
            singles[r] = (env, obs, info)
            # A finished car's last observation (the same_step reset replaced it in obs).
            final = np.where((term | trunc)[:, None], info.get("final_obs", obs), obs)
            stepped[r] = (final, rew, term, trunc, info)
        for i, r in enumerate(roads):
            final, rew, term, trunc, info = stepped[int(r)]
            assert np.array_equal(obs_p[i], final[i])
            assert rew_p[i] == rew[i] and term_p[i] == term[i] and trunc_p[i] == trunc[i]
            assert info_p["s"][i] == info["s"][i] and info_p["D"][i] == info["D"][i]
        if (term_p | trunc_p).any():
            break


def test_each_road_has_its_own_reward():
    rewards = [RoadReward(10.0 * (k + 1)) for k in range(len(ROADS))]
    env = PooledDrivingEnv(N, ROADS, rewards, autoreset_mode="same_step",
                           autoreset_options=OPTS)  # fmt: skip
    _, info = env.reset(seed=3, options=OPTS)
    seen = set()
    for _ in range(40):
        before = env.road.copy()
        _, reward, _, _, info = env.step(keep_lane(info, torque=0.3))
        # The step's reward belongs to the road the car drove during the step.
        assert np.array_equal(reward, 10.0 * (before + 1))
        assert np.array_equal(info["reward_terms"]["road_value"], reward)
        seen.update(before.tolist())
    assert len(seen) >= 2


def test_weights_and_bad_roads():
    env = PooledDrivingEnv(N, ROADS, weights=[0, 0, 1, 0], autoreset_mode="disabled")
    _, info = env.reset(seed=0, options=OPTS)
    assert set(info["road"].tolist()) == {2}
    with pytest.raises(ValueError, match="not in the pool"):
        env.reset(options={"road": 9})
    with pytest.raises(ValueError, match="weights"):
        PooledDrivingEnv(N, ROADS, weights=[1, 1])
    with pytest.raises(ValueError, match="empty"):
        PooledDrivingEnv(N, [])


def test_a_bad_start_changes_no_car():
    env = PooledDrivingEnv(N, ROADS, autoreset_mode="disabled")
    _, info = env.reset(seed=0, options={"road": 0})
    before = (info["road"].copy(), info["s"].copy())
    # Road 0 (paper17) has a barricade in the right lane at 300 m: the last car would start
    # in it.
    bad = {"road": np.array([1] * (N - 1) + [0]), "station_m": np.array([50.0] * (N - 1) + [300.0])}
    with pytest.raises(ValueError, match="inside an obstacle"):
        env.reset(options=bad)
    assert np.array_equal(env.road, before[0])
    _, info = env.reset(options={"reset_mask": np.zeros(N, dtype=bool)})
    assert np.array_equal(info["s"], before[1])
