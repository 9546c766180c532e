"""Dynamic batch size: the paper's Algorithm 1.

B starts at 512 and MB at 256. Whenever an episode runs longer (in steps) than any before,
max_length takes that step count and

    rem = 2 · max_length mod MB;   B = max(B, 2 · max_length − rem)

so B is about twice the longest episode and always a whole number of minibatches: one
update then holds whole long episodes, and the batch grows with the agent's skill.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass
class DynamicBatchSize:
    batch_size: int = 512
    minibatch_size: int = 256
    dynamic: bool = True  # False: fixed batch (ablation), observe() only tracks max_length
    max_batch_size: int | None = None  # a cap for memory, in whole minibatches
    max_length: int = 0

    def observe(self, episode_step: int) -> bool:
        """Report the step count an episode has reached; True when B changed."""
        if episode_step <= self.max_length:
            return False
        self.max_length = int(episode_step)
        if not self.dynamic:
            return False
        rem = (2 * self.max_length) % self.minibatch_size
        new_b = max(self.batch_size, 2 * self.max_length - rem)
        if self.max_batch_size is not None:
            cap = self.max_batch_size - self.max_batch_size % self.minibatch_size
            new_b = min(new_b, max(cap, self.batch_size))
        changed = new_b != self.batch_size
        self.batch_size = new_b
        return changed

    def state_dict(self) -> dict[str, Any]:
        return {
            "batch_size": self.batch_size,
            "minibatch_size": self.minibatch_size,
            "dynamic": self.dynamic,
            "max_batch_size": self.max_batch_size,
            "max_length": self.max_length,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for k, v in state.items():
            setattr(self, k, v)
