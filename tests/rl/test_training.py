"""The training loop on the fake env: metrics, exact resume, learning, ablation options."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from tests.rl.conftest import make_toy_trainer, small_config
from workers.rl.callbacks import Callback, EvalCallback, FunctionCallback, TimeBudget
from workers.rl.checkpoint import load_checkpoint, load_policy
from workers.rl.metrics import read_metrics
from workers.rl.train import LAST_CHECKPOINT, train

REQUIRED = (
    "charts/episodic_return", "charts/episodic_length", "charts/rounds_completed",
    "charts/batch_size", "charts/SPS", "losses/policy", "losses/value", "losses/entropy",
    "losses/approx_kl", "losses/clipfrac", "losses/explained_variance",
    "charts/end_reason/collision", "charts/end_reason/rounds_completed",
    "rewards/speed_match", "rewards/track_position_match", "rewards/steering_smoothness",
    "rewards/torque_smoothness", "rewards/termination",
)  # fmt: skip


def test_train_writes_metrics_checkpoint_and_summary(tmp_path: Path) -> None:
    cfg = small_config(total_steps=300)
    seen: list[dict] = []
    progress: list[tuple[int, int]] = []

    def on_update(trainer, row: dict) -> None:
        seen.append(row)
        progress.append((trainer.global_step, trainer.config.total_steps))

    summary = train(make_toy_trainer(cfg, tmp_path), [FunctionCallback(on_update=on_update)])
    rows = read_metrics(tmp_path / "metrics.jsonl")
    assert len(rows) == len(seen) == summary["updates"] >= 4
    for key in REQUIRED:
        assert key in rows[-1], key
    assert summary["global_step"] >= 300 and progress[-1] == (summary["global_step"], 300)
    assert Path(summary["checkpoint"]).is_file()
    json.loads((tmp_path / "summary.json").read_text())
    _policy, config, state = load_policy(summary["checkpoint"])
    assert config.hidden_sizes == (64, 64) and state["global_step"] == summary["global_step"]


def test_should_stop_saves_and_returns(tmp_path: Path) -> None:
    cfg = small_config(total_steps=10_000)
    calls = iter([False, False, True])
    saved: list[tuple[int, Path]] = []
    callback = FunctionCallback(
        should_stop=lambda _t: next(calls),
        on_checkpoint=lambda t, path: saved.append((t.update, path)),
    )
    summary = train(make_toy_trainer(cfg, tmp_path), [callback])
    assert not summary["finished"] and summary["updates"] == 2
    # The stop wrote last.pt once, and the callback heard of it.
    assert saved == [(2, tmp_path / LAST_CHECKPOINT)]
    assert load_checkpoint(tmp_path / LAST_CHECKPOINT)["update"] == 2


class _Recorder(Callback):
    def __init__(self) -> None:
        self.events: list[tuple[str, int]] = []

    def on_training_start(self, trainer) -> None:
        self.events.append(("start", trainer.update))

    def on_update(self, trainer, row) -> None:
        self.events.append(("update", row["update"]))

    def on_checkpoint(self, trainer, path) -> None:
        self.events.append(("checkpoint", trainer.update))

    def on_training_end(self, trainer) -> None:
        self.events.append(("end", trainer.update))


def test_callbacks_hear_updates_checkpoints_and_the_end_in_order(tmp_path: Path) -> None:
    cfg = small_config(
        total_steps=5 * 64, dynamic_batch=False, checkpoint_every_updates=2,
        update_on_completed_rounds=False,
    )  # fmt: skip
    rec = _Recorder()
    train(make_toy_trainer(cfg, tmp_path), [rec])
    ev = rec.events
    assert ev[0] == ("start", 0) and ev[-1] == ("end", 5)
    assert [e for e in ev if e[0] == "update"] == [("update", k) for k in range(1, 6)]
    # every second update, and the final save at update 5 (not at a checkpoint boundary)
    assert [e for e in ev if e[0] == "checkpoint"] == [("checkpoint", 2), ("checkpoint", 4),
                                                       ("checkpoint", 5)]  # fmt: skip
    assert ev.index(("checkpoint", 2)) == ev.index(("update", 2)) + 1


def test_eval_callback_runs_every_n_updates_and_restores_training_mode(tmp_path: Path) -> None:
    cfg = small_config(total_steps=6 * 64, dynamic_batch=False, update_on_completed_rounds=False)
    seen: list[tuple[int, bool]] = []

    def evaluate(trainer) -> dict:
        trainer.policy.eval()
        seen.append((trainer.update, trainer.policy.training))
        return {"update": trainer.update}

    cb = EvalCallback(evaluate, every_updates=2)
    trainer = make_toy_trainer(cfg, tmp_path)
    train(trainer, [cb])
    assert seen == [(2, False), (4, False), (6, False)]
    assert cb.points == [{"update": 2}, {"update": 4}, {"update": 6}]
    assert trainer.policy.training
    with pytest.raises(ValueError, match="every_minutes or every_updates"):
        EvalCallback(evaluate)


def test_time_budget_stops_on_training_time(tmp_path: Path) -> None:
    cfg = small_config(total_steps=10**9)
    trainer = make_toy_trainer(cfg, tmp_path)
    trainer.elapsed_s = 59.0  # as if resumed from a run that trained 59 s
    budget = TimeBudget(minutes=1.0)
    assert not budget.should_stop(trainer)
    trainer.elapsed_s = 60.0
    assert budget.should_stop(trainer)
    assert trainer.run(callbacks=[budget]) is False and trainer.update == 0


def _params(trainer) -> list[torch.Tensor]:
    return [p.detach().clone() for p in trainer.policy.parameters()]


def test_resume_reproduces_the_same_next_update(tmp_path: Path) -> None:
    cfg = small_config(total_steps=10_000, checkpoint_every_updates=3)
    a = make_toy_trainer(cfg, tmp_path / "a")
    a.run(until_step=1)
    while a.update < 3:
        a.iteration()
        if a.update % cfg.checkpoint_every_updates == 0:
            a.save(tmp_path / "at3.pt")
            a.reset_all()
    a.iteration()  # update 4 in the uninterrupted run
    expected, expected_step = _params(a), a.global_step
    expected_metrics = a.last_metrics

    b = make_toy_trainer(cfg, tmp_path / "b")
    b.load(tmp_path / "at3.pt")
    assert b.update == 3
    b.iteration()
    assert b.global_step == expected_step
    for pa, pb in zip(expected, _params(b), strict=True):
        torch.testing.assert_close(pa, pb, rtol=0, atol=0)
    for key in ("losses/policy", "losses/value", "charts/episodic_return"):
        assert b.last_metrics[key] == expected_metrics[key] or (
            np.isnan(b.last_metrics[key]) and np.isnan(expected_metrics[key])
        )
    state = load_checkpoint(tmp_path / "at3.pt")
    assert {"model", "optimizer", "batch_size", "rng", "global_step", "update"} <= set(state)


def test_run_checkpoints_resume_exactly_through_train(tmp_path: Path) -> None:
    # The uninterrupted run trains 6 updates; the other stops after 3 (a checkpoint) and
    # resumes from it: both end with identical weights.
    cfg = small_config(total_steps=10_000, checkpoint_every_updates=3, dynamic_batch=False)
    steps_per_update = cfg.batch_size
    full = small_config(**{**cfg.to_dict(), "total_steps": 6 * steps_per_update})
    a = make_toy_trainer(full, tmp_path / "a")
    train(a)
    half = small_config(**{**cfg.to_dict(), "total_steps": 3 * steps_per_update})
    b = make_toy_trainer(half, tmp_path / "b")
    train(b)
    c = make_toy_trainer(full, tmp_path / "c")
    train(c, resume=tmp_path / "b/checkpoints/last.pt")
    assert c.update == a.update == 6
    for pa, pc in zip(_params(a), _params(c), strict=True):
        torch.testing.assert_close(pa, pc, rtol=0, atol=0)


def test_dynamic_batch_grows_with_episode_length(tmp_path: Path) -> None:
    cfg = small_config(total_steps=3_000, max_batch_size=4096, minibatch_size=32)
    t = make_toy_trainer(cfg, tmp_path)
    t.run()
    rows = read_metrics(tmp_path / "metrics.jsonl")
    for r in rows:
        m = r["charts/max_episode_length"]
        rem = (2 * m) % 32
        assert r["charts/next_batch_size"] == max(64, 2 * m - rem)
    assert rows[-1]["charts/next_batch_size"] > 64


def test_actions_are_clipped_for_the_env_but_stored_unclipped(tmp_path: Path) -> None:
    from workers.rl.rollout import EpisodeTracker, collect_rollout

    t = make_toy_trainer(small_config(), tmp_path)
    # Push the steering means to the bound so that many samples leave [-1, 1].
    with torch.no_grad():
        t.policy.actor[-1].bias[:3] = 50.0
    t.reset_all()
    sent: list[np.ndarray] = []
    step = t.env.step
    t.env.step = lambda a: (sent.append(np.array(a)), step(a))[1]
    roll, _ = collect_rollout(t.env, t.policy, t.obs, 16, EpisodeTracker(4), t.batch,
                              t._reset_cars, t.gen)  # fmt: skip
    assert roll.clipped_fraction > 0.1
    assert np.abs(roll.actions).max() > 1.0
    assert np.abs(np.concatenate(sent)).max() <= 1.0
    # the stored log-prob is that of the unclipped sample
    obs = torch.from_numpy(roll.obs[0])
    from workers.rl import mixture

    lp = mixture.log_prob(t.policy.mixture(obs), torch.from_numpy(roll.actions[0]))
    np.testing.assert_allclose(lp.detach().numpy(), roll.logprobs[0], rtol=1e-5)


def test_gaussian_ablation_trains_a_single_gaussian(tmp_path: Path) -> None:
    cfg = small_config(total_steps=200, policy="gaussian")
    trainer = make_toy_trainer(cfg, tmp_path)
    summary = train(trainer)
    assert summary["global_step"] >= 200
    assert trainer.policy.n_components == 1 and trainer.policy.mixer is None
    params = trainer.policy.mixture(torch.zeros(5, trainer.policy.obs_dim))
    assert params.log_weights.shape[-1] == 1
    _policy, config, _ = load_policy(summary["checkpoint"])
    assert config.policy == "gaussian" and config.n_components == 1


def test_no_rsi_ablation_starts_every_episode_on_the_start_line(tmp_path: Path) -> None:
    cfg = small_config(total_steps=400, rsi=False, reset_after_update=True)
    trainer = make_toy_trainer(cfg, tmp_path)
    starts: list[dict] = []
    reset = trainer.env.reset
    trainer.env.reset = lambda seed=None, options=None: (starts.append(dict(options)),
                                                         reset(seed, options))[1]  # fmt: skip
    train(trainer)
    assert len(starts) > 1
    for opts in starts:
        assert set(opts) == {"reset_mask", "speed_kmh"}  # no station: the start line
        np.testing.assert_array_equal(opts["speed_kmh"], cfg.start_speed_kmh)


def test_rsi_starts_are_drawn_from_the_expert(tmp_path: Path) -> None:
    cfg = small_config(total_steps=400, reset_after_update=True)
    trainer = make_toy_trainer(cfg, tmp_path)
    starts: list[dict] = []
    reset = trainer.env.reset
    trainer.env.reset = lambda seed=None, options=None: (starts.append(dict(options)),
                                                         reset(seed, options))[1]  # fmt: skip
    train(trainer)
    speeds = np.concatenate([o["speed_kmh"] for o in starts])
    assert "station_m" in starts[0] and speeds.min() >= 30.0 and speeds.max() <= 90.0
    assert np.unique(speeds).size > 1


def test_fixed_batch_ablation_keeps_the_batch_size(tmp_path: Path) -> None:
    cfg = small_config(total_steps=1_200, dynamic_batch=False, max_batch_size=4096)
    train(make_toy_trainer(cfg, tmp_path))
    rows = read_metrics(tmp_path / "metrics.jsonl")
    # (a rollout may end early when a car completes its rounds: B is an upper bound)
    assert all(r["charts/batch_size"] <= 64 for r in rows)
    assert all(r["charts/next_batch_size"] == 64 for r in rows)
    # episodes long enough that a dynamic B would have grown past 64 (2 x length)
    assert max(r["charts/max_episode_length"] for r in rows) > 40
    # (test_dynamic_batch_grows_with_episode_length: the same run grows B when dynamic)


def test_short_training_improves_the_return(tmp_path: Path) -> None:
    cfg = small_config(total_steps=12_000, batch_size=256, minibatch_size=64, seed=3)
    t = make_toy_trainer(cfg, tmp_path)
    t.run()
    rows = read_metrics(tmp_path / "metrics.jsonl")
    rets = [r["charts/episodic_return"] for r in rows if r["charts/episodic_return"] is not None]
    first, last = np.mean(rets[:3]), np.mean(rets[-3:])
    assert last > first + 0.5 * abs(first), (first, last)


def test_a_run_sets_the_simulators_kernel_threads(tmp_path: Path) -> None:
    import numba as nb

    from workers.errors import UserError
    from workers.sim.observation import set_observation_threads

    try:
        set_observation_threads(nb.config.NUMBA_NUM_THREADS)
        make_toy_trainer(small_config(total_steps=64), tmp_path).run()
        assert nb.get_num_threads() == 1  # the default: beside other work, 1 is faster
    finally:
        set_observation_threads(nb.config.NUMBA_NUM_THREADS)
    with pytest.raises(UserError, match="sim_threads must be 1 or more"):
        small_config(sim_threads=0)


def test_a_policy_starts_the_same_whatever_thread_count_ran_before(tmp_path: Path) -> None:
    """The orthogonal init's QR differs in its last bits between 1 and 2 torch threads; a
    trainer sets its own count first, so the first training in a process starts as a later
    one (a stopped study's resumed trainings are compared with uninterrupted ones)."""
    threads = torch.get_num_threads()
    weights = []
    try:
        for before in (2, 1):
            torch.set_num_threads(before)
            trainer = make_toy_trainer(
                small_config(hidden_sizes=(600, 600)), tmp_path / f"t{before}"
            )
            weights.append({k: v.clone() for k, v in trainer.policy.state_dict().items()})
    finally:
        torch.set_num_threads(threads)
    for k in weights[0]:
        torch.testing.assert_close(weights[0][k], weights[1][k], rtol=0, atol=0)
