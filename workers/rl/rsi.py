"""Reference state initialisation (Peng et al. 2018, as the paper's Methods F).

Each episode starts at a random sample of an expert drive (its station, track position and,
when known, heading relative to the road) with a speed drawn from U(30, 90) km/h, so the
agent sees every part of the track from the start of training instead of only the start
line.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from workers.sim.start import START_SPEED_RANGE_KMH as DEFAULT_SPEED_RANGE_KMH


class ReferenceStateSampler:
    """Draws start states from pooled expert samples (station in lap, D, heading)."""

    def __init__(
        self,
        station_m: np.ndarray,
        track_position_m: np.ndarray,
        heading_rad: np.ndarray | None = None,
        speed_range_kmh: tuple[float, float] = DEFAULT_SPEED_RANGE_KMH,
        track_length_m: float | None = None,
    ) -> None:
        self.station_m = np.asarray(station_m, dtype=np.float64).ravel()
        if track_length_m is not None:
            # Start stations are positions in the lap, whatever lap the expert was on.
            self.station_m = np.mod(self.station_m, track_length_m)
        self.track_position_m = np.asarray(track_position_m, dtype=np.float64).ravel()
        self.heading_rad = None if heading_rad is None else np.asarray(heading_rad).ravel()
        if self.station_m.size == 0 or self.station_m.shape != self.track_position_m.shape:
            raise ValueError("RSI needs matching, non-empty station and track-position arrays")
        if self.heading_rad is not None and self.heading_rad.shape != self.station_m.shape:
            raise ValueError("heading_rad must match station_m")
        lo, hi = speed_range_kmh
        if not 0.0 < lo <= hi:
            raise ValueError("speed_range_kmh must be (low, high) with 0 < low <= high")
        self.speed_range_kmh = (float(lo), float(hi))

    @classmethod
    def from_drives(
        cls,
        drives: Sequence[Any],
        track_length_m: float,
        speed_range_kmh: tuple[float, float] = DEFAULT_SPEED_RANGE_KMH,
        road_heading_fn: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> ReferenceStateSampler:
        """Pool the samples of `workers.human.drive.Drive` records (practice rounds left out).

        `road_heading_fn(station_in_lap)` gives the road's world heading; with it, starts
        take the expert's heading relative to the road, without it they start aligned.
        """
        used = [d for d in drives if not getattr(d, "practice", False)]
        if not used:
            raise ValueError("RSI needs at least one non-practice expert drive")
        s = np.mod(np.concatenate([d["s_m"] for d in used]), track_length_m)
        dd = np.concatenate([d["D_m"] for d in used])
        heading = None
        if road_heading_fn is not None:
            world = np.concatenate([d["heading_rad"] for d in used])
            rel = world - road_heading_fn(s)
            heading = np.angle(np.exp(1j * rel))  # wrap to (-π, π]
        return cls(s, dd, heading, speed_range_kmh, track_length_m)

    @classmethod
    def from_reference(
        cls,
        reference: Any,
        speed_range_kmh: tuple[float, float] = DEFAULT_SPEED_RANGE_KMH,
    ) -> ReferenceStateSampler:
        """Start on the expert's mean track position at any grid station of a HumanReference.

        A fallback when the expert's drives are not at hand: the GP mean is the average of
        those drives, so its points are places the expert drove through.
        """
        g = reference.D_mean.shape[0]
        s = np.arange(g) * reference.grid_step_m
        return cls(s, reference.D_mean, None, speed_range_kmh, reference.track_length_m)

    def sample(self, n: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        idx = rng.integers(0, self.station_m.size, size=n)
        out = {
            "station_m": self.station_m[idx],
            "track_position_m": self.track_position_m[idx],
            "speed_kmh": rng.uniform(*self.speed_range_kmh, size=n),
        }
        if self.heading_rad is not None:
            out["heading_rad"] = self.heading_rad[idx]
        return out
