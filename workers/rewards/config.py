"""Weights of the reward terms: the paper's (Methods D, eq. 1-2) and drivelab's default.

Presets (`RewardConfig.from_preset`):
- `paper`: the paper's four terms with c1 = 20, c2 = 100, c3 = 10 and -100 on termination.
- `drivelab` (the default): the paper's terms and constants plus `cap_excess_torque`
  (weight 20 per unit of scaled torque), the torque that the 100 km/h cap absorbs. Without
  it the learner sees the same next state for every torque from ≈ 0.31 to 1 at the cap, and
  the shipped paper-preset agent rode the cap (README, learning section).
- `shaped`: `drivelab` plus `speed_error_decrease` (weight 20 per km/h), potential-based
  shaping that tells the learner in the same step whether its torque brought the car closer
  to the human speed (README, learning section: with the cap term alone the agent still
  settles at the cap, holding just the torque that keeps it there).
- `banded`: `shaped` plus `track_position_in_band` (weight 2.4 per σ of the expert's D),
  the track-position error in units of the expert's spread at that station. At the settled
  lanes' σ of 0.12 m it doubles c1; through a lane change (σ ≈ 0.8 m) it adds 3 per m
  (README, learning section: the agents lose most of their D misses on the settled lanes).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, Literal

from workers.errors import UserError

RewardMode = Literal["deterministic", "stochastic"]

# The paper's weights. Units: the speed term is in km/h per step, so c1 converts metres of
# track-position error into "km/h", c2 and c3 convert the change of a scaled command.
PAPER_C1_PER_M = 20.0
PAPER_C2_STEERING = 100.0
PAPER_C3_TORQUE = 10.0
PAPER_TERMINATION_REWARD = -100.0
# Per unit of scaled torque beyond the torque that holds the cap: the scale of c1 (per m).
CAP_EXCESS_WEIGHT_PER_TORQUE = 20.0
# Per km/h by which a step brings the speed closer to the human's: the scale of c1 (per m).
SPEED_SHAPING_WEIGHT_PER_KMH = 20.0
# The expert's σ of D on a settled lane (the synthetic expert's heteroscedastic fit, m).
SETTLED_LANE_SIGMA_M = 0.12
# Per σ of the expert's D: the band term weighs a settled lane's metre as much as c1 does.
BAND_POSITION_WEIGHT_PER_SIGMA = PAPER_C1_PER_M * SETTLED_LANE_SIGMA_M
PresetName = Literal["paper", "drivelab", "shaped", "banded"]
PRESETS: tuple[str, ...] = ("drivelab", "paper", "shaped", "banded")
DEFAULT_PRESET: PresetName = "drivelab"


def _paper_weights() -> dict[str, float]:
    return {
        "speed_match": 1.0,
        "track_position_match": PAPER_C1_PER_M,
        "steering_smoothness": PAPER_C2_STEERING,
        "torque_smoothness": PAPER_C3_TORQUE,
    }


def _drivelab_weights() -> dict[str, float]:
    return {**_paper_weights(), "cap_excess_torque": CAP_EXCESS_WEIGHT_PER_TORQUE}


def _shaped_weights() -> dict[str, float]:
    return {**_drivelab_weights(), "speed_error_decrease": SPEED_SHAPING_WEIGHT_PER_KMH}


def _banded_weights() -> dict[str, float]:
    return {**_shaped_weights(), "track_position_in_band": BAND_POSITION_WEIGHT_PER_SIGMA}


def preset_weights(name: str) -> dict[str, float]:
    """The term weights of a preset (see the module doc)."""
    if name == "paper":
        return _paper_weights()
    if name == "drivelab":
        return _drivelab_weights()
    if name == "shaped":
        return _shaped_weights()
    if name == "banded":
        return _banded_weights()
    raise UserError(f"unknown reward preset {name!r}; choose one of {', '.join(PRESETS)}")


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

    `path_per_lap` (stochastic mode): draw a new sample path at every lap, not once per
    episode (the paper's eq. 2), so that a policy told its path (`intent_features`) drives
    a different line each round, as the expert does.

    `path_spread` (stochastic mode): the paths' deviation from their mean is scaled by
    this; 1 is the expert's own spread, 0 the mean path. A training may raise it from 0 to
    1 (`TrainConfig.path_spread_ramp_minutes`), so that it learns the mean line before the
    expert's variations around it; evaluations always tell the expert's full spread.
    """

    mode: RewardMode = "deterministic"
    weights: dict[str, float] = field(default_factory=_drivelab_weights)
    termination_reward: float = PAPER_TERMINATION_REWARD
    termination_replaces: bool = True
    path_per_lap: bool = False
    path_spread: float = 1.0  # share of the sample paths' deviation from their mean (1: all)

    def __post_init__(self) -> None:
        if not 0.0 <= self.path_spread <= 1.0:
            raise UserError(
                f"reward.path_spread must be within 0-1 (1: the expert's spread, 0: the mean "
                f"path), got {self.path_spread}"
            )
        if self.mode not in ("deterministic", "stochastic"):
            raise UserError(
                f"unknown reward mode {self.mode!r}; use 'deterministic' or 'stochastic'"
            )
        from workers.rewards.terms import TERMS

        unknown = sorted(set(self.weights) - set(TERMS))
        if unknown:
            raise UserError(
                f"unknown reward terms {unknown}; known terms: {', '.join(sorted(TERMS))}"
            )

    @classmethod
    def from_preset(cls, name: str, mode: RewardMode = "deterministic") -> RewardConfig:
        """`paper` or `drivelab` (the default weights), in either mode."""
        return cls(mode=mode, weights=preset_weights(name))

    def preset(self) -> str | None:
        """The preset whose weights and termination these are, or None (custom)."""
        for name in PRESETS:
            if (
                self.weights == preset_weights(name)
                and self.termination_reward == PAPER_TERMINATION_REWARD
                and self.termination_replaces
            ):
                return name
        return None

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RewardConfig:
        return cls(**data)
