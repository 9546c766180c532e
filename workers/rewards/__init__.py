"""The paper's reward (Methods D) as named, weighted terms: deterministic and stochastic.

`DrivingReward` implements the simulator's `RewardFn` protocol (`workers/sim/reward.py`).
It compares the agent with a human reference (`ReferencePaths`, plain arrays on a station
grid) at the agent's station; the reference comes from a GP fit (`from_driver_gp`) or from
any arrays a test builds by hand.
"""

from workers.rewards.config import RewardConfig
from workers.rewards.driving_reward import DrivingReward
from workers.rewards.reference import HumanReference, ReferencePaths, from_driver_gp
from workers.rewards.terms import TERMS, TermInputs

__all__ = [
    "TERMS",
    "DrivingReward",
    "HumanReference",
    "ReferencePaths",
    "RewardConfig",
    "TermInputs",
    "from_driver_gp",
]
