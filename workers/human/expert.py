"""Expert selection: the most stable participant, as the paper chose its expert.

Criterion (lower is better): the lane-keeping RMS, the root-mean-square distance of D from
the nearest lane center (±3 m) over the recorded samples that are settled in a lane
(|D| >= 1.5 m and lateral speed below 0.3 m/s, i.e. not changing lanes), pooled over the
recorded rounds. A participant
with a round that ended early (collision, off road, too slow) cannot be the expert.
Practice rounds are never used.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from workers.human.drive import Drive
from workers.sim.track import RIGHT_LANE_CENTER_M

SETTLED_MIN_ABS_D_M = 1.5
SETTLED_MAX_LATERAL_MPS = 0.3


@dataclass(frozen=True)
class DriverScore:
    driver: str
    rounds: int
    lane_keeping_rms_m: float
    incomplete_rounds: int

    @property
    def eligible(self) -> bool:
        return self.incomplete_rounds == 0 and self.rounds > 0


@dataclass(frozen=True)
class ExpertChoice:
    driver: str
    scores: tuple[DriverScore, ...]  # every participant, best first

    def to_dict(self) -> dict:
        return {
            "expert": self.driver,
            "criterion": "lane-keeping RMS of D from the nearest lane center (settled samples)",
            "scores": [s.__dict__ | {"eligible": s.eligible} for s in self.scores],
        }


def settled_deviation(drive: Drive) -> np.ndarray:
    """D minus the nearest lane center, at the samples settled in a lane."""
    d = drive["D_m"]
    if len(d) < 2:
        return np.zeros(0)
    lateral = np.abs(np.gradient(d, drive["t_s"]))
    settled = (np.abs(d) >= SETTLED_MIN_ABS_D_M) & (lateral < SETTLED_MAX_LATERAL_MPS)
    return np.abs(d[settled]) - RIGHT_LANE_CENTER_M


def lane_keeping_rms(drives: Sequence[Drive]) -> float:
    dev = np.concatenate([settled_deviation(dr) for dr in drives]) if drives else np.zeros(0)
    if dev.size == 0:
        return float("inf")
    return float(np.sqrt(np.mean(dev**2)))


def score_drivers(drives: Sequence[Drive]) -> list[DriverScore]:
    scores = []
    for name in sorted({d.driver for d in drives}):
        recorded = [d for d in drives if d.driver == name and not d.practice]
        incomplete = sum("end_reason" in d.meta for d in recorded)
        scores.append(DriverScore(name, len(recorded), lane_keeping_rms(recorded), incomplete))
    return sorted(scores, key=lambda s: (not s.eligible, s.lane_keeping_rms_m))


def select_expert(drives: Sequence[Drive]) -> ExpertChoice:
    scores = score_drivers(drives)
    eligible = [s for s in scores if s.eligible]
    if not eligible:
        raise ValueError(
            "no participant completed all recorded rounds; record more rounds or participants"
        )
    return ExpertChoice(eligible[0].driver, tuple(scores))
