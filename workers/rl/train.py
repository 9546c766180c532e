"""PPO-MDN training: one readable loop (rollout -> GAE -> PPO update -> log/checkpoint).

`Trainer` holds the state that a checkpoint saves and restores; `train()` runs one to the
end with callbacks (workers.rl.callbacks). The trainer knows the env API and the reward
protocol only: `workers.pipeline.training` builds the real env, reward and expert.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from workers.rl.batch_size import DynamicBatchSize
from workers.rl.callbacks import Callback, CallbackList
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
from workers.rl.rollout import EpisodeTracker, collect_rollout
from workers.rl.rsi import ReferenceStateSampler
from workers.sim.core import END_REASONS
from workers.sim.observation import set_observation_threads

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
        # The orthogonal init's QR depends on the thread count in its last bits: set it, so
        # that a policy starts the same whatever ran before it in this process.
        torch.set_num_threads(config.torch_threads)
        self.policy = policy_from_config(config)
        space = getattr(env, "single_observation_space", None)
        if space is not None and space.shape != (self.policy.obs_dim,):
            raise ValueError(
                f"env states have shape {space.shape} but the policy takes "
                f"{self.policy.obs_dim} values; build the env with "
                f"lookahead_features={config.lookahead_features} and "
                f"curvature_preview={config.curvature_preview}, wrapped in IntentObservation "
                f"if intent_features (here {config.intent_features})"
            )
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
        self.hp = PPOHyper.from_config(config)
        self.global_step = 0
        self.update = 0
        self.episodes = 0
        self.elapsed_s = 0.0
        self.stage = 0  # stages applied so far (workers.rl.stages); the config holds their values
        self.tracker = EpisodeTracker(self.num_envs)
        self.metrics = MetricsWriter(self.out_dir / METRICS_FILE)
        self.obs: np.ndarray | None = None
        self.last_metrics: dict[str, Any] = {}
        self.saved_update = -1  # update count of the newest checkpoint written
        self.callbacks = CallbackList()  # those of the current run(); save() tells them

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
            "stage": self.stage,
            "human_band": self.human_band,
            "meta": self.meta,
        }

    def save(self, path: str | Path | None = None) -> Path:
        """Write a checkpoint (default: checkpoints/last.pt); callbacks' on_checkpoint see
        the regular ones (those at the default path)."""
        target = save_checkpoint(path or self.out_dir / LAST_CHECKPOINT, self.state())
        if path is None:
            self.saved_update = self.update
            self.callbacks.on_checkpoint(self, target)
        return target

    def load(self, path: str | Path) -> None:
        state = load_checkpoint(path)
        saved = TrainConfig.from_dict(state["config"])
        for key in (
            "policy",
            "n_components",
            "hidden_sizes",
            "num_envs",
            "lookahead_features",
            "curvature_preview",
            "intent_features",
        ):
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
        self.stage = int(state.get("stage", 0))
        if self.config.lr_decay_start_minutes is None:
            # When a stage's decay began is the run's history: a resumed stage re-applied at
            # the start must not restart it
            self.config.lr_decay_start_minutes = saved.lr_decay_start_minutes
        self.human_band = state.get("human_band") or self.human_band
        self.meta = {**state.get("meta", {}), **self.meta}
        self.obs = None  # the next run() resets all cars, as the original run did

    # --- one iteration ------------------------------------------------------------------
    def iteration(self) -> dict[str, Any]:
        cfg = self.config
        if self.obs is None:
            self.reset_all()
        assert self.obs is not None
        if cfg.path_spread_ramp_minutes is not None:
            # The reward holds this same RewardConfig; set before the rollout, from the run's
            # clock alone, so a resumed run asks for the spread the original did.
            cfg.reward.path_spread = cfg.path_spread_at(self.elapsed_s / 60.0)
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
        lr *= cfg.lr_decay_factor(self.elapsed_s / 60.0) * cfg.lr_warmup_factor(self.update)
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
            "charts/stage": self.stage,
            "charts/path_spread": cfg.reward.path_spread,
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
        self, until_step: int | None = None, callbacks: Iterable[Callback] | None = None
    ) -> bool:
        """Train until `until_step` (default: config.total_steps); False if a callback's
        should_stop ended it early (a checkpoint is saved then)."""
        cfg = self.config
        if callbacks is not None:
            self.callbacks = CallbackList(callbacks)
        target = cfg.total_steps if until_step is None else min(until_step, cfg.total_steps)
        torch.set_num_threads(cfg.torch_threads)
        set_observation_threads(cfg.sim_threads)
        self.callbacks.on_training_start(self)
        while self.global_step < target:
            if self.callbacks.should_stop(self):
                if self.saved_update != self.update:
                    self.save()
                return False
            row = self.iteration()
            if self.update % cfg.log_every_updates == 0:
                self.metrics.write(row)
            self.callbacks.on_update(self, row)
            # A callback may have evaluated the policy with other thread settings.
            torch.set_num_threads(cfg.torch_threads)
            if self.update % cfg.checkpoint_every_updates == 0:
                self.save()
                self.reset_all()
            elif cfg.reset_after_update:
                self.reset_all()
        return True


def train(
    trainer: Trainer,
    callbacks: Iterable[Callback] = (),
    resume: str | Path | None = None,
) -> dict[str, Any]:
    """Train a prepared Trainer to its config's total_steps; returns a summary (also written
    to summary.json in its output folder).

    `resume`: a checkpoint to continue from exactly (same weights, optimiser, batch size,
    RNG, step count); `config.total_steps` may be raised to train longer.
    The real simulator's Trainer comes from `workers.pipeline.training.setup_training`;
    tests pass one on a fake env.
    """
    config = trainer.config
    out = trainer.out_dir
    if resume is not None:
        trainer.load(resume)
    (out / "config.json").write_text(json.dumps(config.to_dict(), indent=2))
    finished = trainer.run(callbacks=callbacks)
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
    trainer.callbacks.on_training_end(trainer)
    return summary
