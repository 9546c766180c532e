"""The pluggable reward: what the simulator hands a reward function at every step.

The simulator knows nothing of learning; reward functions (see `workers/rewards/`) are
given to the env and called once per step with a whole batch of cars.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass
class StepBatch:
    """One step of n cars; every field is an array of shape (n,)."""

    station_m: np.ndarray  # cumulative station, laps counted
    station_in_lap_m: np.ndarray  # station modulo the track length
    track_position_m: np.ndarray  # D, right lane positive
    speed_kmh: np.ndarray
    steering: np.ndarray  # scaled commands applied this step (after clipping)
    torque: np.ndarray
    prev_steering: np.ndarray
    prev_torque: np.ndarray
    terminated: np.ndarray  # bool: collision, off road, too slow or wrong way


class RewardFn(Protocol):
    def reset(self, env_ids: np.ndarray, rng: np.random.Generator) -> None:
        """A new episode starts for these cars (a stochastic reward draws its path here)."""

    def __call__(self, batch: StepBatch) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Total reward (n,) and its named terms, each (n,)."""
