"""The training loop on the fake env: metrics, exact resume, learning, ablation options."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from tests.rl.conftest import make_toy_trainer, small_config
from workers.rl.checkpoint import load_checkpoint, load_policy
from workers.rl.metrics import read_metrics
from workers.rl.train import train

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
    summary = train(
        cfg,
        tmp_path,
        trainer=make_toy_trainer(cfg, tmp_path),
        on_metrics=seen.append,
        progress=lambda done, total: progress.append((done, total)),
    )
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
    summary = train(cfg, tmp_path, trainer=make_toy_trainer(cfg, tmp_path),
                    should_stop=lambda: next(calls))  # fmt: skip
    assert not summary["finished"] and summary["updates"] == 2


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
    train(full, tmp_path / "a", trainer=a)
    half = small_config(**{**cfg.to_dict(), "total_steps": 3 * steps_per_update})
    b = make_toy_trainer(half, tmp_path / "b")
    train(half, tmp_path / "b", trainer=b)
    c = make_toy_trainer(full, tmp_path / "c")
    train(full, tmp_path / "c", trainer=c, resume=tmp_path / "b/checkpoints/last.pt")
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


@pytest.mark.parametrize("kw", [{"policy": "gaussian"}, {"rsi": False}, {"dynamic_batch": False}])
def test_ablation_options_train(tmp_path: Path, kw: dict) -> None:
    cfg = small_config(total_steps=200, **kw)
    summary = train(cfg, tmp_path, trainer=make_toy_trainer(cfg, tmp_path))
    assert summary["global_step"] >= 200
    if kw.get("dynamic_batch") is False:
        assert all(r["charts/batch_size"] == 64 for r in read_metrics(tmp_path / "metrics.jsonl"))


def test_short_training_improves_the_return(tmp_path: Path) -> None:
    cfg = small_config(total_steps=12_000, batch_size=256, minibatch_size=64, seed=3)
    t = make_toy_trainer(cfg, tmp_path)
    t.run()
    rows = read_metrics(tmp_path / "metrics.jsonl")
    rets = [r["charts/episodic_return"] for r in rows if r["charts/episodic_return"] is not None]
    first, last = np.mean(rets[:3]), np.mean(rets[-3:])
    assert last > first + 0.5 * abs(first), (first, last)
