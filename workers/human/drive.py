"""The drive record: one round of driving as 10 Hz samples, with who drove it and where.

A drive is what every later stage consumes (GP fits, rewards, evaluation, clips), whoever
drove it: a person, the synthetic driver model, an agent, or an imported file.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

SAMPLE_RATE_HZ = 10.0

# Sample columns, in CSV order, with their units in the name.
COLUMNS: tuple[str, ...] = (
    "t_s",  # time since the start of the round
    "s_m",  # station along the centerline, cumulative over laps
    "lap",  # lap index of the station (0 for the first lap from the start line)
    "x_m",
    "y_m",
    "heading_rad",  # world heading of the car
    "D_m",  # signed track position, right lane positive, [-6, 6]
    "V_kmh",  # speed
    "steering",  # scaled steering command in [-1, 1] (±25°)
    "torque",  # scaled torque in [-1, 1], negative brakes
)


def sample_row(info: dict, step: int) -> list[float]:
    """One sample in `COLUMNS` order from the simulator's step `info`, `step` steps into the
    round. Every recorder of drives (the synthetic driver, a person in the browser) uses it."""
    return [
        step / SAMPLE_RATE_HZ,
        info["s"],
        info["lap"],
        info["x"],
        info["y"],
        info["heading"],
        info["D"],
        info["V"],
        info["steering"],
        info["torque"],
    ]


class DriveSource(StrEnum):
    """Who drove: the names stored with every drive (CSV column `source`, the database)."""

    PERSON = "person"
    SYNTHETIC = "synthetic"  # the synthetic driver model (always labelled synthetic)
    AGENT = "agent"  # a trained policy, recorded by an evaluation
    IMPORT = "import"  # an imported file of unknown origin


SOURCES: tuple[str, ...] = tuple(s.value for s in DriveSource)


@dataclass
class Drive:
    """One round of one driver on one track and obstacle layout.

    `samples` maps each name of `COLUMNS` to a float64 array of the same length.
    `round` counts from 1 within a session; `practice` marks familiarisation rounds, which
    expert selection and GP fits leave out.
    """

    track: str
    layout: str
    driver: str
    source: str
    round: int
    samples: dict[str, np.ndarray]
    practice: bool = False
    layout_seed: int | None = None
    meta: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.source not in SOURCES:
            raise ValueError(f"unknown source {self.source!r}; choose one of {', '.join(SOURCES)}")
        self.source = DriveSource(self.source).value  # a plain str, also when given a member
        missing = [c for c in COLUMNS if c not in self.samples]
        if missing:
            raise ValueError(f"drive samples lack columns {missing}")
        n = len(self.samples["t_s"])
        for c in COLUMNS:
            arr = np.asarray(self.samples[c], dtype=np.float64)
            if arr.shape != (n,):
                raise ValueError(f"column {c} has shape {arr.shape}, expected ({n},)")
            self.samples[c] = arr

    def __len__(self) -> int:
        return len(self.samples["t_s"])

    def __getitem__(self, column: str) -> np.ndarray:
        return self.samples[column]

    def station_in_lap(self, track_length_m: float) -> np.ndarray:
        """Station within the lap, in [0, track length): the GP's input."""
        return np.mod(self.samples["s_m"], track_length_m)
