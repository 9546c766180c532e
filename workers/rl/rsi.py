"""Reference state initialisation (Peng et al. 2018, as the paper's Methods F).

Each episode starts at a random sample of an expert drive (its station, track position and,
when known, heading relative to the road) with a speed drawn from U(30, 90) km/h, so the
agent sees every part of the track from the start of training instead of only the start
line.

On a road where the expert drives far below 90 km/h (the `alternating` layout: a barricade
every 50 m, the expert at ~36 km/h), a U(30, 90) start mostly puts the car where no
driver could avoid the next barricade, so the `"expert"` speed mode starts it at the
expert's mean speed at that station instead, within ±EXPERT_SPEED_JITTER of it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from workers.sim.car import MAX_SPEED_KMH
from workers.sim.start import START_SPEED_RANGE_KMH as DEFAULT_SPEED_RANGE_KMH

RSI_SPEED_MODES = ("uniform", "expert")
EXPERT_SPEED_JITTER = 0.15  # fraction: an "expert" start is at V_mean(s) x U(0.85, 1.15)
MIN_START_SPEED_KMH = 5.0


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
        self.speed_mode = "uniform"
        self._speed_profile: tuple[np.ndarray, np.ndarray, float] | None = None

    def use_expert_speed(
        self, grid_step_m: float, speed_kmh: np.ndarray, track_length_m: float
    ) -> None:
        """Start at the expert's mean speed (km/h on a grid of `grid_step_m` over a lap of
        `track_length_m`), jittered, instead of U(speed_range_kmh)."""
        speed = np.asarray(speed_kmh, dtype=np.float64).ravel()
        if speed.size < 2 or grid_step_m <= 0.0 or track_length_m <= 0.0:
            raise ValueError("the expert's speed profile needs a positive step and 2+ values")
        self._speed_profile = (np.arange(speed.size) * grid_step_m, speed, float(track_length_m))
        self.speed_mode = "expert"

    def _speeds(self, station_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        n = station_m.size
        if self._speed_profile is None:
            return rng.uniform(*self.speed_range_kmh, size=n)
        grid, speed, period = self._speed_profile
        mean = np.interp(station_m, grid, speed, period=period)
        jitter = rng.uniform(1.0 - EXPERT_SPEED_JITTER, 1.0 + EXPERT_SPEED_JITTER, size=n)
        return np.clip(mean * jitter, MIN_START_SPEED_KMH, MAX_SPEED_KMH)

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
            "speed_kmh": self._speeds(self.station_m[idx], rng),
        }
        if self.heading_rad is not None:
            out["heading_rad"] = self.heading_rad[idx]
        return out
