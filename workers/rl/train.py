"""PPO-MDN training: one readable loop (rollout -> GAE -> PPO update -> log/checkpoint).

`train()` is the entry point for the CLI and the job service; `Trainer` holds the state
that a checkpoint saves and restores.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from workers.rl.batch_size import DynamicBatchSize
from workers.rl.checkpoint import (
    load_checkpoint,
    policy_from_config,
    restore_rng,
    rng_state,
    save_checkpoint,
)
from workers.rl.config import TrainConfig
from workers.rl.gae import compute_gae
from workers.rl.metrics import MetricsWriter
from workers.rl.ppo import PPOBatch, PPOHyper, ppo_update
from workers.rl.rollout import END_REASONS, EpisodeTracker, collect_rollout
from workers.rl.rsi import ReferenceStateSampler

ProgressFn = Callable[[int, int], None]  # (env steps done, total env steps)
StopFn = Callable[[], bool]
MetricsFn = Callable[[dict[str, Any]], None]

LAST_CHECKPOINT = "checkpoints/last.pt"
METRICS_FILE = "metrics.jsonl"
RSI_RETRIES = 20


def _mean(xs: list[float] | list[int]) -> float:
    return float(np.mean(xs)) if xs else float("nan")


class Trainer:
    """The state of one run. `env` must follow the BatchedDrivingEnv API with autoreset
    disabled and the reward already plugged in; `build_env` makes the real one."""

    def __init__(
        self,
        config: TrainConfig,
        out_dir: str | Path,
        env: Any,
        rsi: ReferenceStateSampler | None = None,
        human_band: dict[str, Any] | None = None,
        meta: dict[str, str] | None = None,
    ) -> None:
        if config.rsi and rsi is None:
            raise ValueError("rsi=True needs a ReferenceStateSampler; or set rsi=False")
        self.config = config
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.env = env
        self.rsi = rsi
        self.human_band = human_band or {}
        self.meta = dict(meta or {})
        self.num_envs = int(env.num_envs)
        if self.num_envs != config.num_envs:
            raise ValueError(f"env has {self.num_envs} cars but config.num_envs={config.num_envs}")
        torch.manual_seed(config.seed)
        self.policy = policy_from_config(config)
        self.optimizer = torch.optim.Adam(
            self.policy.parameters(), lr=config.learning_rate, eps=1e-5
        )
        self.batch = DynamicBatchSize(
            batch_size=config.batch_size,
            minibatch_size=config.minibatch_size,
            dynamic=config.dynamic_batch,
            max_batch_size=config.max_batch_size,
        )
        self.np_rng = np.random.default_rng(config.seed)
        self.gen = torch.Generator().manual_seed(config.seed)
        self.hp = PPOHyper(
            update_epochs=config.update_epochs,
            minibatch_size=config.minibatch_size,
            clip_coef=config.clip_coef,
            clip_vloss=config.clip_vloss,
            norm_adv=config.norm_adv,
            ent_coef=config.ent_coef,
            vf_coef=config.vf_coef,
            max_grad_norm=config.max_grad_norm,
            target_kl=config.target_kl,
            bf16_autocast=config.bf16_autocast,
        )
        self.global_step = 0
        self.update = 0
        self.episodes = 0
        self.elapsed_s = 0.0
        self.tracker = EpisodeTracker(self.num_envs)
        self.metrics = MetricsWriter(self.out_dir / METRICS_FILE)
        self.obs: np.ndarray | None = None
        self.last_metrics: dict[str, Any] = {}
        self.saved_update = -1  # update count of the newest checkpoint written

    # --- environment resets -------------------------------------------------------------
    def _reset_options(self, mask: np.ndarray) -> dict[str, Any]:
        opts: dict[str, Any] = {"reset_mask": mask}
        if self.config.rsi:
            assert self.rsi is not None
            opts.update(self.rsi.sample(self.num_envs, self.np_rng))
        else:
            opts["speed_kmh"] = np.full(self.num_envs, self.config.start_speed_kmh)
        return opts

    def _reset(self, mask: np.ndarray, seed: int | None = None) -> np.ndarray:
        # The simulator refuses starts inside a barricade or off the road (ValueError, with
        # nothing reset): draw again; an expert's own samples never hit that in practice.
        for _ in range(RSI_RETRIES):
            try:
                obs, _ = self.env.reset(seed=seed, options=self._reset_options(mask))
                return np.asarray(obs, dtype=np.float32)
            except ValueError:
                if not self.config.rsi:
                    raise
        raise ValueError(
            f"no valid start in {RSI_RETRIES} reference-state draws; check the expert data "
            "matches the track and layout, or train with rsi=False"
        )

    def _reset_cars(self, mask: np.ndarray) -> np.ndarray:
        return self._reset(mask)

    def reset_all(self) -> None:
        """New episodes for every car, seeded from (seed, update): a resumed run starts its
        next rollout from exactly the state the uninterrupted run did."""
        seed = int(self.config.seed) * 1_000_003 + self.update
        self.obs = self._reset(np.ones(self.num_envs, dtype=bool), seed)
        self.tracker.clear()

    # --- checkpoints --------------------------------------------------------------------
    def state(self) -> dict[str, Any]:
        return {
            "config": self.config.to_dict(),
            "model": self.policy.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "batch_size": self.batch.state_dict(),
            "rng": rng_state(self.np_rng, self.gen),
            "global_step": self.global_step,
            "update": self.update,
            "episodes": self.episodes,
            "elapsed_s": self.elapsed_s,
            "human_band": self.human_band,
            "meta": self.meta,
        }

    def save(self, path: str | Path | None = None) -> Path:
        target = save_checkpoint(path or self.out_dir / LAST_CHECKPOINT, self.state())
        self.saved_update = self.update
        return target

    def load(self, path: str | Path) -> None:
        state = load_checkpoint(path)
        saved = TrainConfig.from_dict(state["config"])
        for key in ("policy", "n_components", "hidden_sizes", "num_envs"):
            if getattr(saved, key) != getattr(self.config, key):
                raise ValueError(
                    f"checkpoint has {key}={getattr(saved, key)!r} but this run has "
                    f"{getattr(self.config, key)!r}; resume with the checkpoint's settings"
                )
        self.policy.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.batch.load_state_dict(state["batch_size"])
        restore_rng(state["rng"], self.np_rng, self.gen)
        self.global_step = int(state["global_step"])
        self.update = int(state["update"])
        self.episodes = int(state["episodes"])
        self.elapsed_s = float(state["elapsed_s"])
        self.human_band = state.get("human_band") or self.human_band
        self.meta = {**state.get("meta", {}), **self.meta}
        self.obs = None  # the next run() resets all cars, as the original run did

    # --- one iteration ------------------------------------------------------------------
    def iteration(self) -> dict[str, Any]:
        cfg = self.config
        if self.obs is None:
            self.reset_all()
        assert self.obs is not None
        t0 = time.perf_counter()
        b = self.batch.batch_size
        num_steps = max(1, b // self.num_envs)
        rollout, self.obs = collect_rollout(
            self.env,
            self.policy,
            self.obs,
            num_steps,
            self.tracker,
            self.batch,
            self._reset_cars,
            self.gen,
            reward_scale=cfg.reward_scale,
            stop_on_completed_rounds=cfg.update_on_completed_rounds,
        )
        t1 = time.perf_counter()
        adv, ret = compute_gae(
            rollout.rewards,
            rollout.values,
            rollout.next_values,
            rollout.terminated,
            rollout.truncated,
            cfg.gamma,
            cfg.gae_lambda,
        )
        data = PPOBatch(
            obs=torch.from_numpy(rollout.obs.reshape(-1, rollout.obs.shape[-1])),
            actions=torch.from_numpy(rollout.actions.reshape(-1, rollout.actions.shape[-1])),
            logprobs=torch.from_numpy(rollout.logprobs.reshape(-1)),
            advantages=torch.from_numpy(adv.reshape(-1).astype(np.float32)),
            returns=torch.from_numpy(ret.reshape(-1).astype(np.float32)),
            values=torch.from_numpy(rollout.values.reshape(-1).astype(np.float32)),
        )
        lr = cfg.learning_rate
        if cfg.anneal_lr:
            lr = cfg.learning_rate * max(0.0, 1.0 - self.global_step / cfg.total_steps)
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        if cfg.update_threads != cfg.torch_threads:
            torch.set_num_threads(cfg.update_threads)
        losses = ppo_update(self.policy, self.optimizer, data, self.hp, self.gen)
        if cfg.update_threads != cfg.torch_threads:
            torch.set_num_threads(cfg.torch_threads)
        t2 = time.perf_counter()
        self.global_step += rollout.num_transitions
        self.update += 1
        self.episodes += len(rollout.episode_returns)
        self.elapsed_s += t2 - t0
        row: dict[str, Any] = {
            "global_step": self.global_step,
            "update": self.update,
            "time_s": round(self.elapsed_s, 3),
            "charts/episodic_return": _mean(rollout.episode_returns),
            "charts/episodic_length": _mean(rollout.episode_lengths),
            "charts/rounds_completed": _mean(rollout.episode_rounds),
            "charts/episodes": len(rollout.episode_returns),
            "charts/batch_size": rollout.num_transitions,
            "charts/next_batch_size": self.batch.batch_size,
            "charts/max_episode_length": self.batch.max_length,
            "charts/learning_rate": lr,
            "charts/action_clip_fraction": rollout.clipped_fraction,
            "charts/SPS": rollout.num_transitions / max(t2 - t0, 1e-9),
            "charts/rollout_s": t1 - t0,
            "charts/update_s": t2 - t1,
        }
        for reason in END_REASONS:
            row[f"charts/end_reason/{reason}"] = rollout.end_reasons.get(reason, 0)
        row.update(losses)
        for name, value in sorted(rollout.term_means.items()):
            row[f"rewards/{name}"] = value
        self.last_metrics = row
        return row

    def run(
        self,
        until_step: int | None = None,
        progress: ProgressFn | None = None,
        should_stop: StopFn | None = None,
        on_metrics: MetricsFn | None = None,
    ) -> bool:
        """Train until `until_step` (default: config.total_steps); False if stopped early."""
        cfg = self.config
        target = cfg.total_steps if until_step is None else min(until_step, cfg.total_steps)
        torch.set_num_threads(cfg.torch_threads)
        while self.global_step < target:
            if should_stop is not None and should_stop():
                if self.saved_update != self.update:
                    self.save()
                return False
            row = self.iteration()
            if self.update % cfg.log_every_updates == 0:
                self.metrics.write(row)
            if on_metrics is not None:
                on_metrics(row)
            if progress is not None:
                progress(self.global_step, cfg.total_steps)
            if self.update % cfg.checkpoint_every_updates == 0:
                self.save()
                self.reset_all()
            elif cfg.reset_after_update:
                self.reset_all()
        return True


def build_env(config: TrainConfig, reward_fn: Any, num_envs: int | None = None) -> Any:
    """The real batched simulator with the reward plugged in and autoreset off."""
    import workers.sim as sim

    return sim.BatchedDrivingEnv(
        num_envs or config.num_envs,
        track=config.track,
        layout=config.layout,
        layout_seed=config.layout_seed,
        reward_fn=reward_fn,
        max_rounds=config.max_rounds,
        autoreset_mode="disabled",
    )


def make_trainer(
    config: TrainConfig, out_dir: str | Path, meta: dict[str, str] | None = None
) -> Trainer:
    """A Trainer on the real simulator, with the expert reference and RSI built or loaded."""
    from workers.rewards import DrivingReward
    from workers.rl.expert import expert_setup

    expert = expert_setup(config, Path(out_dir))
    reference = expert.reference
    reward_fn = DrivingReward(reference.paths(config.reward.mode), config.reward)
    env = build_env(config, reward_fn)
    band: dict[str, Any] = {
        "grid_step_m": reference.grid_step_m,
        "track_length_m": reference.track_length_m,
        "D_mean": reference.D_mean.astype(np.float32),
        "D_std": reference.D_std.astype(np.float32),
        "V_mean": reference.V_mean.astype(np.float32),
        "V_std": reference.V_std.astype(np.float32),
    }
    if expert.human_gp is not None:
        band["human_gp"] = expert.human_gp  # DriverGP bytes: evaluation compares GP to GP
    return Trainer(config, out_dir, env, expert.rsi if config.rsi else None, band, meta)


def train(
    config: TrainConfig,
    out_dir: str | Path,
    progress: ProgressFn | None = None,
    should_stop: StopFn | None = None,
    on_metrics: MetricsFn | None = None,
    resume: str | Path | None = None,
    trainer: Trainer | None = None,
) -> dict[str, Any]:
    """Train a PPO-MDN agent; returns a summary (also written to out_dir/summary.json).

    `resume`: a checkpoint to continue from exactly (same weights, optimiser, batch size,
    RNG, step count); `config.total_steps` may be raised to train longer.
    `trainer`: a prepared Trainer (tests use a fake env); default: the real simulator.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    trainer = trainer or make_trainer(config, out)
    if resume is not None:
        trainer.load(resume)
    (out / "config.json").write_text(json.dumps(config.to_dict(), indent=2))
    finished = trainer.run(progress=progress, should_stop=should_stop, on_metrics=on_metrics)
    ckpt = trainer.out_dir / LAST_CHECKPOINT
    if trainer.saved_update != trainer.update:
        # Not at a checkpoint boundary: save now (a resume then starts fresh episodes).
        # At a boundary the checkpoint was written before the reset, and rewriting it after
        # the reset would shift the RNG state that an exact resume depends on.
        ckpt = trainer.save()
    last = trainer.last_metrics
    summary = {
        "finished": finished,
        "global_step": trainer.global_step,
        "updates": trainer.update,
        "episodes": trainer.episodes,
        "minutes": trainer.elapsed_s / 60.0,
        "checkpoint": str(ckpt),
        "metrics": str(out / METRICS_FILE),
        "last": {
            k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in last.items()
        },
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary
