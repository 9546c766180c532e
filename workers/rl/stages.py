"""A second training stage: new reward weights and PPO step settings in the middle of a run.

The benchmark's `two-stage` preset learns to drive with the paper's reward and then, once a
validation drive completes its rounds without a collision (or at a deadline), goes on with
the drivelab reward, a smaller step and a KL limit (README, Learning: from scratch the
drivelab reward had not learnt to drive in 25 minutes, and the paper's reward speeds up
again once it drives).

`Stage.apply(trainer)` changes the run's own `TrainConfig` in place: the reward function
holds the same `RewardConfig` object (`workers.pipeline.training.setup_training`), so the
next step is rewarded with the new weights, and checkpoints record the config in force.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from workers.errors import UserError
from workers.rl.callbacks import Callback
from workers.rl.ppo import PPOHyper

# What a stage may change: the reward's weights and the update's step settings. Everything
# that shapes the networks, the env or the batch stays fixed for the whole run.
STAGE_FIELDS = ("learning_rate", "anneal_lr", "lr_decay_end_minutes", "target_kl", "ent_coef",
                "clip_coef", "update_epochs")  # fmt: skip


@dataclass(frozen=True)
class Stage:
    """The changes of one stage: a reward preset (None: keep the weights) and TrainConfig
    fields of STAGE_FIELDS."""

    reward_preset: str | None = None
    changes: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        bad = sorted(set(self.changes) - set(STAGE_FIELDS))
        if bad:
            raise UserError(f"a stage cannot change {bad}; it may change {', '.join(STAGE_FIELDS)}")
        if self.reward_preset is not None:
            from workers.rewards.config import preset_weights

            preset_weights(self.reward_preset)  # an unknown name fails here, not mid-run

    def apply(self, trainer: Any) -> None:
        from workers.rewards.config import preset_weights

        cfg = trainer.config
        if self.reward_preset is not None:
            cfg.reward.weights = preset_weights(self.reward_preset)
        for key, value in self.changes.items():
            setattr(cfg, key, value)
        if "lr_decay_end_minutes" in self.changes and cfg.lr_decay_start_minutes is None:
            # The decay runs from the switch: the stage's full step first, 0 at the end. A
            # resumed run keeps its checkpoint's start.
            cfg.lr_decay_start_minutes = round(float(trainer.elapsed_s) / 60.0, 4)
            if not cfg.lr_decay_start_minutes < cfg.lr_decay_end_minutes:
                raise UserError(
                    f"the stage starts at {cfg.lr_decay_start_minutes:g} minutes, after its "
                    f"step size should be 0 ({cfg.lr_decay_end_minutes:g} minutes)"
                )
        trainer.hp = PPOHyper.from_config(cfg)
        trainer.stage += 1


class StageSwitch(Callback):
    """Applies `stage` once: when `offer(trainer, ready=True)` is called (the bench does after
    each validation drive), or after `by_minutes` of training at the latest. A run resumed
    from a checkpoint written after the switch applies it again at the start (the
    checkpoint's stage count says so), so the resumed run trains as the original did.

    `switched` records when and why: {"minutes", "env_steps", "reason"}.
    """

    def __init__(self, stage: Stage, by_minutes: float) -> None:
        if by_minutes < 0:
            raise UserError("the stage deadline must be 0 minutes or more")
        self.stage = stage
        self.by_s = 60.0 * by_minutes
        self.switched: dict[str, Any] | None = None

    def _switch(self, trainer: Any, reason: str) -> None:
        self.stage.apply(trainer)
        self.switched = {"minutes": round(float(trainer.elapsed_s) / 60.0, 2),
                         "env_steps": int(trainer.global_step), "reason": reason}  # fmt: skip

    def on_training_start(self, trainer: Any) -> None:
        if self.switched is None and trainer.stage >= 1:
            trainer.stage -= 1  # apply() counts it again
            self._switch(trainer, "resumed after the switch")

    def offer(self, trainer: Any, ready: bool) -> bool:
        """Switch now if `ready` and not yet switched; True if this call switched."""
        if ready and self.switched is None:
            self._switch(trainer, "validation drive completed its rounds without a collision")
            return True
        return False

    def on_update(self, trainer: Any, row: dict[str, Any]) -> None:
        if self.switched is None and float(trainer.elapsed_s) >= self.by_s:
            self._switch(trainer, f"deadline of {self.by_s / 60.0:g} minutes")
