"""Human-likeness measures that need a driver's rounds, not only two fits.

- `fraction_in_band`: the share of a driver's points inside a fit's 99 % band at the same
  stations. Against the heteroscedastic fit (the default measure) the band follows the
  expert's own round-to-round spread (±0.4 m on D); against the paper's homoscedastic fit
  it is one width everywhere (±1.7 m), which lane-change timing inflates.
- `lap_variance`: the round-to-round variance along s: each round resampled onto a common
  grid (bins of `bin_m`), the variance over rounds per bin, smoothed along s.
- `variance_ratio`: agent / expert lap-to-lap variance along s, for the paper's claim that
  the stochastic reward recovers the second moment. Its median and the share of s where it
  lies in [0.5, 2] summarise it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d

from workers.errors import UserError
from workers.gp.estimator import ArcLengthGP

VAR_BIN_M = 5.0  # resampling grid of the rounds (a D wander lasts ~100 m)
VAR_SMOOTH_M = 25.0  # smoothing of the variance along s (7 rounds give noisy variances)
RATIO_LOW, RATIO_HIGH = 0.5, 2.0
MIN_ROUNDS = 2


def fraction_in_band(fit: ArcLengthGP, s_m: np.ndarray, y: np.ndarray) -> float:
    """Share of the points (s, y) inside fit's mean ± band_z·std at their station."""
    s = np.asarray(s_m, dtype=np.float64)
    yy = np.asarray(y, dtype=np.float64)
    if s.size == 0:
        return float("nan")
    if fit.periodic:
        s = np.mod(s, float(fit.track_length_m))
    mean, std = fit.predict(s)
    return float(np.mean(np.abs(yy - mean) <= float(fit.band_z) * std))


def rounds_on_grid(
    s_m: np.ndarray, y: np.ndarray, round_ids: np.ndarray, track_length_m: float,
    bin_m: float = VAR_BIN_M,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """(bin centres, (R, B) per-round bin means; NaN where a round has no point)."""
    length = float(track_length_m)
    n_bins = max(1, round(length / bin_m))
    width = length / n_bins
    s = np.mod(np.asarray(s_m, dtype=np.float64), length)
    yy = np.asarray(y, dtype=np.float64)
    rr = np.asarray(round_ids)
    ids = np.unique(rr)
    out = np.full((ids.size, n_bins), np.nan)
    b = np.minimum((s / width).astype(np.int64), n_bins - 1)
    for k, r in enumerate(ids):
        sel = rr == r
        total = np.bincount(b[sel], weights=yy[sel], minlength=n_bins)
        cnt = np.bincount(b[sel], minlength=n_bins)
        out[k] = np.where(cnt > 0, total / np.maximum(cnt, 1), np.nan)
    return (np.arange(n_bins) + 0.5) * width, out


def lap_variance(
    s_m: np.ndarray, y: np.ndarray, round_ids: np.ndarray, track_length_m: float,
    bin_m: float = VAR_BIN_M, smooth_m: float = VAR_SMOOTH_M,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """(bin centres, round-to-round variance per bin, smoothed over smooth_m; NaN where
    fewer than two rounds passed)."""
    centres, per_round = rounds_on_grid(s_m, y, round_ids, track_length_m, bin_m)
    n = np.sum(np.isfinite(per_round), axis=0)
    if per_round.shape[0] < MIN_ROUNDS:
        raise UserError(
            f"{per_round.shape[0]} round(s): a lap-to-lap variance needs at least "
            f"{MIN_ROUNDS} rounds; drive more rounds"
        )
    mean = np.nanmean(np.where(n >= MIN_ROUNDS, per_round, np.nan), axis=0)
    sq = np.nansum((per_round - mean) ** 2, axis=0)
    dof = np.maximum(n - 1, 0).astype(np.float64)
    sigma = max(smooth_m / (centres[1] - centres[0] if centres.size > 1 else 1.0), 0.5)
    sq = np.where(n >= MIN_ROUNDS, sq, 0.0)
    dof = np.where(n >= MIN_ROUNDS, dof, 0.0)
    num = gaussian_filter1d(sq, sigma, mode="wrap")
    den = gaussian_filter1d(dof, sigma, mode="wrap")
    var = np.where(den > 0.5, num / np.maximum(den, 1e-12), np.nan)
    return centres, var


@dataclass
class VarianceRatio:
    """agent / expert lap-to-lap variance along s (bins where both are defined)."""

    s_m: np.ndarray
    ratio: np.ndarray
    median: float
    fraction_in_range: float  # share of s with RATIO_LOW <= ratio <= RATIO_HIGH

    def summary(self) -> dict[str, float]:
        return {"median": self.median, "fraction_in_0.5_2": self.fraction_in_range}


def variance_ratio(
    agent: tuple[np.ndarray, np.ndarray, np.ndarray],
    expert: tuple[np.ndarray, np.ndarray, np.ndarray],
    track_length_m: float,
    bin_m: float = VAR_BIN_M,
    smooth_m: float = VAR_SMOOTH_M,
) -> VarianceRatio:
    """Ratio of lap-to-lap variances; each argument is (s_m, y, round_ids)."""
    s_a, var_a = lap_variance(*agent, track_length_m, bin_m, smooth_m)
    _, var_e = lap_variance(*expert, track_length_m, bin_m, smooth_m)
    ok = np.isfinite(var_a) & np.isfinite(var_e) & (var_e > 0)
    ratio = np.full(var_a.shape, np.nan)
    ratio[ok] = var_a[ok] / var_e[ok]
    if not ok.any():
        return VarianceRatio(s_a, ratio, float("nan"), float("nan"))
    inside = (ratio[ok] >= RATIO_LOW) & (ratio[ok] <= RATIO_HIGH)
    return VarianceRatio(s_a, ratio, float(np.median(ratio[ok])), float(np.mean(inside)))
