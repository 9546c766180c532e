import numpy as np
import pytest

from workers.sim import BatchedDrivingEnv, DrivingEnv

from .drivers import keep_lane

N = 5
OPTS = {"random_start": True}


class SpeedReward:
    def __init__(self):
        self.resets = []

    def reset(self, env_ids, rng):
        self.resets.extend(int(i) for i in env_ids)

    def __call__(self, batch):
        r = batch.speed_kmh - 10 * np.abs(batch.track_position_m - 3) - 100 * batch.terminated
        return r, {"r": r}


def noisy_actions(infos, t):
    acts = keep_lane(infos, torque=0.3)
    # Weaving steering so that some cars crash or leave the road, exercising the resets.
    acts[..., 0] += 0.08 * np.sin(0.05 * t * (1 + np.arange(acts.shape[0])[..., None][..., 0]))
    return acts


@pytest.mark.parametrize("mode", ["same_step", "next_step"])
def test_batch_equals_independent_single_envs(mode):
    batch = BatchedDrivingEnv(
        N, reward_fn=SpeedReward(), autoreset_mode=mode, autoreset_options=OPTS
    )
    singles = [DrivingEnv(reward_fn=SpeedReward()) for _ in range(N)]
    obs_b, info_b = batch.reset(seed=10, options=OPTS)
    obs_s, _info_s = zip(*[e.reset(seed=10 + i, options=OPTS) for i, e in enumerate(singles)],
                        strict=True)  # fmt: skip
    assert np.array_equal(obs_b, np.stack(obs_s))
    pending = np.zeros(N, dtype=bool)  # next_step: single env i resets at this step
    ends = 0
    for t in range(600):
        acts = noisy_actions(info_b, t)
        obs_b, rew_b, term_b, trunc_b, info_b = batch.step(acts)
        for i, env in enumerate(singles):
            if pending[i]:
                o, _ = env.reset(options=OPTS)
                pending[i] = False
                assert rew_b[i] == 0.0 and not term_b[i]
                assert np.array_equal(obs_b[i], o)
                continue
            o, r, te, tr, inf = env.step(acts[i])
            assert r == rew_b[i] and te == term_b[i] and tr == trunc_b[i]
            assert inf["end_reason"] == info_b["end_reason"][i]
            assert inf["D"] == info_b["D"][i] and inf["s"] == info_b["s"][i]
            if te or tr:
                ends += 1
                if mode == "same_step":
                    assert np.array_equal(info_b["final_obs"][i], o)
                    o, _ = env.reset(options=OPTS)
                else:
                    pending[i] = True
            assert np.array_equal(obs_b[i], o), (t, i)
    assert ends >= 3  # the comparison went through episode ends and automatic resets


def test_reset_mask_resets_only_those_cars():
    env = BatchedDrivingEnv(3, autoreset_mode="disabled")
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        obs, *_ = env.step(np.tile([0.0, 0.5], (3, 1)))
    mask = np.array([False, True, False])
    obs2, info = env.reset(options={"reset_mask": mask, "station_m": np.array([0, 50.0, 0])})
    assert np.array_equal(obs2[0], obs[0]) and info["s"][1] == pytest.approx(50.0)


def test_disabled_mode_asks_for_reset_of_finished_cars():
    env = BatchedDrivingEnv(2, layout="none", autoreset_mode="disabled")
    env.reset(options={"speed_kmh": 10})
    with pytest.raises(RuntimeError, match="reset_mask"):
        for _ in range(50):
            env.step(np.tile([0.0, -1.0], (2, 1)))


def test_batched_bad_input():
    env = BatchedDrivingEnv(2)
    env.reset()
    with pytest.raises(ValueError, match=r"shape \(2, 2\)"):
        env.step(np.zeros(2))
    with pytest.raises(ValueError, match="autoreset_mode"):
        BatchedDrivingEnv(2, autoreset_mode="sometimes")
    with pytest.raises(ValueError, match="off the road"):
        env.reset(options={"track_position_m": np.array([3.0, 9.0])})


def test_the_kernels_threads_change_no_number():
    """1 thread or all: the same states and infos, step for step (16 cars: the threaded
    kernel)."""
    import numba as nb

    from workers.sim.observation import set_observation_threads

    def drive(threads: int) -> list[np.ndarray]:
        assert set_observation_threads(threads) == min(threads, nb.config.NUMBA_NUM_THREADS)
        env = BatchedDrivingEnv(16, autoreset_mode="same_step", autoreset_options=OPTS)
        obs, infos = env.reset(seed=3, options=OPTS)
        seen = [obs]
        for t in range(60):
            obs, _, _, _, infos = env.step(noisy_actions(infos, t))
            seen += [obs, infos["D"], infos["V"]]
        return seen

    try:
        for a, b in zip(drive(1), drive(64), strict=True):
            np.testing.assert_array_equal(a, b)
    finally:
        set_observation_threads(nb.config.NUMBA_NUM_THREADS)
    with pytest.raises(ValueError, match="at least 1 thread"):
        set_observation_threads(0)
