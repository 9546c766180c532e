"""Training callbacks, in the manner of Stable-Baselines3 (`BaseCallback`, `EvalCallback`).

`Trainer.run(callbacks=...)` calls, for every callback in order:
    on_training_start(trainer)     once, before the first update of this run() call
    on_update(trainer, row)        after each PPO update, with that update's metrics row
    on_checkpoint(trainer, path)   after every checkpoint the trainer writes
    should_stop(trainer)           before each update; True ends the run (a checkpoint is saved)
    on_training_end(trainer)       once, when run() returns
The CLI draws its progress bar with them, the job service stores metrics and registers
checkpoints, the benchmark evaluates every few minutes of training.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

Row = dict[str, Any]


class Callback:
    """Does nothing; subclasses override what they need."""

    def on_training_start(self, trainer: Any) -> None:
        pass

    def on_update(self, trainer: Any, row: Row) -> None:
        pass

    def on_checkpoint(self, trainer: Any, path: Path) -> None:
        pass

    def should_stop(self, trainer: Any) -> bool:
        return False

    def on_training_end(self, trainer: Any) -> None:
        pass


class CallbackList(Callback):
    def __init__(self, callbacks: Iterable[Callback] = ()) -> None:
        self.callbacks = list(callbacks)

    def on_training_start(self, trainer: Any) -> None:
        for cb in self.callbacks:
            cb.on_training_start(trainer)

    def on_update(self, trainer: Any, row: Row) -> None:
        for cb in self.callbacks:
            cb.on_update(trainer, row)

    def on_checkpoint(self, trainer: Any, path: Path) -> None:
        for cb in self.callbacks:
            cb.on_checkpoint(trainer, path)

    def should_stop(self, trainer: Any) -> bool:
        # Every callback is asked (no short cut): a stop flag may have side effects to record.
        answers = [cb.should_stop(trainer) for cb in self.callbacks]
        return any(answers)

    def on_training_end(self, trainer: Any) -> None:
        for cb in self.callbacks:
            cb.on_training_end(trainer)


class FunctionCallback(Callback):
    """A callback from plain functions, for callers that need one hook."""

    def __init__(
        self,
        on_update: Callable[[Any, Row], None] | None = None,
        on_checkpoint: Callable[[Any, Path], None] | None = None,
        should_stop: Callable[[Any], bool] | None = None,
    ) -> None:
        self._on_update = on_update
        self._on_checkpoint = on_checkpoint
        self._should_stop = should_stop

    def on_update(self, trainer: Any, row: Row) -> None:
        if self._on_update is not None:
            self._on_update(trainer, row)

    def on_checkpoint(self, trainer: Any, path: Path) -> None:
        if self._on_checkpoint is not None:
            self._on_checkpoint(trainer, path)

    def should_stop(self, trainer: Any) -> bool:
        return bool(self._should_stop(trainer)) if self._should_stop is not None else False


class TimeBudget(Callback):
    """Stop once the run has trained `minutes` (training time, not evaluation time)."""

    def __init__(self, minutes: float) -> None:
        self.seconds = 60.0 * minutes

    def should_stop(self, trainer: Any) -> bool:
        return float(trainer.elapsed_s) >= self.seconds


class EvalCallback(Callback):
    """Periodic evaluation: every `every_minutes` of training time and/or `every_updates`
    updates, `evaluate(trainer)` runs and its answer is appended to `points`.

    Evaluation time is not training time: `trainer.elapsed_s` counts updates only. After
    `evaluate` the policy is put back in training mode.
    """

    def __init__(
        self,
        evaluate: Callable[[Any], dict[str, Any]],
        every_minutes: float | None = None,
        every_updates: int | None = None,
    ) -> None:
        if every_minutes is None and every_updates is None:
            raise ValueError("EvalCallback needs every_minutes or every_updates")
        if every_minutes is not None and every_minutes <= 0:
            raise ValueError("every_minutes must be positive")
        if every_updates is not None and every_updates < 1:
            raise ValueError("every_updates must be at least 1")
        self.evaluate = evaluate
        self.every_s = None if every_minutes is None else 60.0 * every_minutes
        self.every_updates = every_updates
        self.points: list[dict[str, Any]] = []
        self._next_s: float | None = None

    def run_now(self, trainer: Any) -> dict[str, Any]:
        point = self.evaluate(trainer)
        trainer.policy.train()
        self.points.append(point)
        return point

    def on_training_start(self, trainer: Any) -> None:
        if self.every_s is not None and self._next_s is None:
            self._next_s = float(trainer.elapsed_s) + self.every_s  # a resumed run: from now

    def on_update(self, trainer: Any, row: Row) -> None:
        due = False
        if self.every_updates is not None and trainer.update % self.every_updates == 0:
            due = True
        if self.every_s is not None:
            if self._next_s is None:
                self._next_s = self.every_s
            if trainer.elapsed_s >= self._next_s:
                due = True
                while self._next_s <= trainer.elapsed_s:
                    self._next_s += self.every_s
        if due:
            self.run_now(trainer)
