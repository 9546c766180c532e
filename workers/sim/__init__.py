"""The 2D driving simulator: tracks and obstacle layouts as data, a pymunk car, a
288-ray range sensor and the paper's 310-value state, as Gymnasium environments.

`import workers.sim` registers `drivelab/ObstacleAvoidance-v0`.
"""

from gymnasium.envs.registration import register, registry

from workers.sim.batched import BatchedDrivingEnv
from workers.sim.env import DrivingEnv
from workers.sim.layouts import LAYOUTS, Layout, Obstacle, get_layout
from workers.sim.reward import RewardFn, StepBatch
from workers.sim.track import Track
from workers.sim.tracks import TRACKS, get_track

ENV_ID = "drivelab/ObstacleAvoidance-v0"

if ENV_ID not in registry:
    register(id=ENV_ID, entry_point="workers.sim.env:DrivingEnv")

__all__ = [
    "ENV_ID",
    "LAYOUTS",
    "TRACKS",
    "BatchedDrivingEnv",
    "DrivingEnv",
    "Layout",
    "Obstacle",
    "RewardFn",
    "StepBatch",
    "Track",
    "get_layout",
    "get_track",
]
