"""Weights of the reward terms, with the paper's defaults (Methods D, eq. 1-2)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, Literal

RewardMode = Literal["deterministic", "stochastic"]

# The paper's weights. Units: the speed term is in km/h per step, so c1 converts metres of
# track-position error into "km/h", c2 and c3 convert the change of a scaled command.
PAPER_C1_PER_M = 20.0
PAPER_C2_STEERING = 100.0
PAPER_C3_TORQUE = 10.0
PAPER_TERMINATION_REWARD = -100.0


def _paper_weights() -> dict[str, float]:
    return {
        "speed_match": 1.0,
        "track_position_match": PAPER_C1_PER_M,
        "steering_smoothness": PAPER_C2_STEERING,
        "torque_smoothness": PAPER_C3_TORQUE,
    }


@dataclass
class RewardConfig:
    """Which terms the reward sums, and with what weight.

    `weights` maps a term name of `workers.rewards.terms.TERMS` to its weight; each term
    returns a value that is already signed (penalties are negative), so weights are positive.
    A term left out of `weights` is not computed. Adding a term: one function in `terms.py`
    and one entry here.

    `termination_reward` is the reward of a terminating step (collision, off road, too slow,
    wrong way). The paper's equation is a case split: that step gets -100 *instead of* the
    sum of terms (`termination_replaces=True`); set it to False to add the penalty instead.
    Reaching the round limit is a truncation, not a termination, and is never penalised.
    """

    mode: RewardMode = "deterministic"
    weights: dict[str, float] = field(default_factory=_paper_weights)
    termination_reward: float = PAPER_TERMINATION_REWARD
    termination_replaces: bool = True

    def __post_init__(self) -> None:
        if self.mode not in ("deterministic", "stochastic"):
            raise ValueError(
                f"unknown reward mode {self.mode!r}; use 'deterministic' or 'stochastic'"
            )
        from workers.rewards.terms import TERMS

        unknown = sorted(set(self.weights) - set(TERMS))
        if unknown:
            raise ValueError(
                f"unknown reward terms {unknown}; known terms: {', '.join(sorted(TERMS))}"
            )

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RewardConfig:
        return cls(**data)
