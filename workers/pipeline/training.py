"""A training on the real simulator: the expert's reward, the batched env, the Trainer."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from workers.pipeline.expert import Expert, human_band, training_expert

if TYPE_CHECKING:
    from workers.rl.callbacks import Callback
    from workers.rl.config import TrainConfig
    from workers.rl.train import Trainer


def training_env(config: TrainConfig, reward_fn: Any, num_envs: int | None = None) -> Any:
    """The batched simulator with the reward plugged in and autoreset off (the trainer
    resets finished cars itself, with reference state initialisation)."""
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


def setup_training(
    config: TrainConfig,
    out_dir: str | Path,
    *,
    expert: Expert | None = None,
    meta: dict[str, str] | None = None,
) -> Trainer:
    """A Trainer on the real simulator; `expert` default: `training_expert(config, out_dir)`
    (cached in the output folder)."""
    from workers.rewards import DrivingReward
    from workers.rl.train import Trainer

    if expert is None:
        expert = training_expert(config, out_dir)
    reward_fn = DrivingReward(expert.reference.paths(config.reward.mode), config.reward)
    env = training_env(config, reward_fn)
    rsi = expert.rsi if config.rsi else None
    return Trainer(config, out_dir, env, rsi, human_band(expert), meta)


def train(
    config: TrainConfig,
    out_dir: str | Path,
    *,
    callbacks: Iterable[Callback] = (),
    resume: str | Path | None = None,
    expert: Expert | None = None,
    meta: dict[str, str] | None = None,
) -> dict[str, Any]:
    """Set up a training and run it to config.total_steps (or until a callback stops it);
    returns the summary that `workers.rl.train.train` writes to summary.json."""
    from workers.rl.train import train as run_trainer

    trainer = setup_training(config, out_dir, expert=expert, meta=meta)
    return run_trainer(trainer, callbacks, resume=resume)
