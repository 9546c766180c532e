"""Human reference curves D(s), V(s) on a station grid, as plain arrays.

The reward needs, at the agent's station, either the human GP means (deterministic reward)
or one of the GP's bounded sample paths (stochastic reward, one path per episode). Keeping
these as arrays decouples the reward from the GP code: tests build them by hand, training
builds them from a `workers.gp.DriverGP` through `from_driver_gp`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from workers.errors import UserError


def _periodic_interp(
    values: np.ndarray, rows: np.ndarray, station_m: np.ndarray, step_m: float, length_m: float
) -> np.ndarray:
    """Linear interpolation of values[rows[i]] at station_m[i] on a periodic grid.

    The grid is 0, step, 2 step, ... (G points) over a lap of `length_m`; between the last
    point and the lap end it interpolates towards the first point, so s and s + L agree.
    """
    g = values.shape[1]
    s = np.mod(np.asarray(station_m, dtype=np.float64), length_m)
    pos = s / step_m
    i0 = np.minimum(np.floor(pos).astype(np.int64), g - 1)
    i1 = (i0 + 1) % g
    # The last cell may be shorter than one step (lap length not a multiple of the step).
    cell = np.where(i0 == g - 1, length_m - (g - 1) * step_m, step_m)
    frac = np.clip((s - i0 * step_m) / cell, 0.0, 1.0)
    v0 = values[rows, i0]
    v1 = values[rows, i1]
    return (1.0 - frac) * v0 + frac * v1


@dataclass
class ReferencePaths:
    """K reference paths of track position D (m) and speed V (km/h) on a station grid.

    `D` and `V` have shape (K, G); grid point j is at station j * grid_step_m within the lap.
    Deterministic reward: K = 1 (the GP means). Stochastic reward: K = 100 sample paths.
    `D_std` (G,), optional, is the expert's predictive σ of D on the same grid: the band's
    half-width over 2.576, which the `track_position_in_band` term measures errors in.
    """

    grid_step_m: float
    D: np.ndarray
    V: np.ndarray
    track_length_m: float | None = None
    D_std: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.D = np.atleast_2d(np.asarray(self.D, dtype=np.float64))
        self.V = np.atleast_2d(np.asarray(self.V, dtype=np.float64))
        if self.D.shape != self.V.shape:
            raise UserError(f"D {self.D.shape} and V {self.V.shape} must have the same shape")
        if self.grid_step_m <= 0:
            raise UserError("grid_step_m must be positive")
        if self.track_length_m is None:
            self.track_length_m = self.D.shape[1] * self.grid_step_m
        if self.D_std is not None:
            self.D_std = np.asarray(self.D_std, dtype=np.float64).reshape(-1)
            if self.D_std.shape != (self.D.shape[1],):
                raise UserError(
                    f"D_std {self.D_std.shape} must have one σ per grid point ({self.D.shape[1]},)"
                )

    @property
    def n_paths(self) -> int:
        return int(self.D.shape[0])

    def at(self, path_ids: np.ndarray, station_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(D_h, V_h) of path path_ids[i] at station_m[i] (any lap; the grid is periodic)."""
        rows = np.asarray(path_ids, dtype=np.int64)
        length = float(self.track_length_m)  # type: ignore[arg-type]
        d = _periodic_interp(self.D, rows, station_m, self.grid_step_m, length)
        v = _periodic_interp(self.V, rows, station_m, self.grid_step_m, length)
        return d, v

    def D_std_at(self, station_m: np.ndarray) -> np.ndarray:
        """The expert's σ of D at station_m[i] (any lap)."""
        if self.D_std is None:
            raise UserError(
                "these reference paths carry no σ of D; build them with "
                "HumanReference.paths(mode), which passes the GP's D_std"
            )
        rows = np.zeros(np.shape(station_m), dtype=np.int64)
        length = float(self.track_length_m)  # type: ignore[arg-type]
        return _periodic_interp(self.D_std[None, :], rows, station_m, self.grid_step_m, length)


@dataclass
class HumanReference:
    """A human driver's GP summary on a grid: means, predictive σ and bounded sample paths.

    The means drive the deterministic reward, the samples the stochastic one, and the band
    mean ± 2.576 σ is what evaluation measures the agent against.
    """

    grid_step_m: float
    track_length_m: float
    D_mean: np.ndarray
    D_std: np.ndarray
    V_mean: np.ndarray
    V_std: np.ndarray
    D_samples: np.ndarray
    V_samples: np.ndarray

    def paths(self, mode: Literal["deterministic", "stochastic"]) -> ReferencePaths:
        if mode == "deterministic":
            d, v = self.D_mean[None, :], self.V_mean[None, :]
        elif mode == "stochastic":
            d, v = self.D_samples, self.V_samples
        else:
            raise UserError(f"unknown mode {mode!r}; use 'deterministic' or 'stochastic'")
        return ReferencePaths(self.grid_step_m, d, v, self.track_length_m, self.D_std)

    def band_at(self, station_m: np.ndarray) -> dict[str, np.ndarray]:
        """Means and σ of D and V at the given stations (interpolated on the periodic grid)."""
        stacked = np.stack([self.D_mean, self.D_std, self.V_mean, self.V_std])
        out = {}
        for i, name in enumerate(("D_mean", "D_std", "V_mean", "V_std")):
            rows = np.full(np.shape(station_m), i, dtype=np.int64)
            out[name] = _periodic_interp(
                stacked, rows, station_m, self.grid_step_m, self.track_length_m
            )
        return out

    def save(self, path: str | Path) -> None:
        np.savez_compressed(path, **self._arrays())

    def _arrays(self) -> dict[str, Any]:
        return {
            "grid_step_m": np.float64(self.grid_step_m),
            "track_length_m": np.float64(self.track_length_m),
            "D_mean": self.D_mean,
            "D_std": self.D_std,
            "V_mean": self.V_mean,
            "V_std": self.V_std,
            "D_samples": self.D_samples,
            "V_samples": self.V_samples,
        }

    @classmethod
    def load(cls, path: str | Path) -> HumanReference:
        with np.load(path) as z:
            return cls(
                grid_step_m=float(z["grid_step_m"]),
                track_length_m=float(z["track_length_m"]),
                D_mean=z["D_mean"],
                D_std=z["D_std"],
                V_mean=z["V_mean"],
                V_std=z["V_std"],
                D_samples=z["D_samples"],
                V_samples=z["V_samples"],
            )

    @classmethod
    def from_driver_gp(
        cls, gp: Any, track_length_m: float | None = None, n_samples: int = 100, seed: int = 0
    ) -> HumanReference:
        """Summarise a fitted `workers.gp.DriverGP` (attributes `D_`, `V_`: `ArcLengthGP`)."""
        d_gp, v_gp = gp.D_, gp.V_
        grid = np.asarray(d_gp.grid_s_m_, dtype=np.float64)
        if not np.allclose(grid, np.asarray(v_gp.grid_s_m_)):
            raise UserError("the D and V fits must share one station grid")
        step = float(grid[1] - grid[0]) if grid.size > 1 else 1.0
        if grid[0] != 0.0:
            raise UserError("the GP grid must start at station 0 of the lap")
        length = float(track_length_m) if track_length_m is not None else grid.size * step
        return cls(
            grid_step_m=step,
            track_length_m=length,
            D_mean=np.asarray(d_gp.mean_, dtype=np.float64),
            D_std=np.asarray(d_gp.std_, dtype=np.float64),
            V_mean=np.asarray(v_gp.mean_, dtype=np.float64),
            V_std=np.asarray(v_gp.std_, dtype=np.float64),
            D_samples=np.asarray(d_gp.sample_paths(n=n_samples, seed=seed), dtype=np.float64),
            V_samples=np.asarray(v_gp.sample_paths(n=n_samples, seed=seed + 1), dtype=np.float64),
        )


def from_driver_gp(
    gp: Any,
    mode: Literal["deterministic", "stochastic"],
    track_length_m: float | None = None,
    n_samples: int = 100,
    seed: int = 0,
) -> ReferencePaths:
    """Reference paths of a fitted `DriverGP`: its means (deterministic) or samples."""
    return HumanReference.from_driver_gp(gp, track_length_m, n_samples, seed).paths(mode)
