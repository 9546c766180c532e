"""Lap-to-lap variance ratio and band fractions on cases with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from workers.gp.measures import fraction_in_band, lap_variance, variance_ratio

LENGTH_M = 500.0


def _rounds(offset_sd: float, n_rounds: int, seed: int) -> tuple[np.ndarray, ...]:
    """Rounds that differ by a constant offset ~ N(0, offset_sd²): variance offset_sd²."""
    rng = np.random.default_rng(seed)
    s1 = np.arange(0.0, LENGTH_M, 2.0)
    offsets = rng.normal(0.0, offset_sd, n_rounds)
    s = np.tile(s1, n_rounds)
    y = np.sin(2 * np.pi * s / LENGTH_M) + np.repeat(offsets, s1.size)
    ids = np.repeat(np.arange(n_rounds), s1.size)
    return s, y, ids


def test_lap_variance_is_the_spread_over_rounds() -> None:
    s, y, ids = _rounds(0.3, 40, seed=1)
    _, var = lap_variance(s, y, ids, LENGTH_M)
    # 40 rounds: the sample variance of the offsets, the same at every station.
    offsets = np.array([y[ids == r][0] - np.sin(0.0) for r in range(40)])
    np.testing.assert_allclose(var, np.var(offsets, ddof=1), rtol=1e-6)


def test_identical_rounds_have_zero_variance_and_ratio() -> None:
    s, y, ids = _rounds(0.0, 5, seed=0)
    _, var = lap_variance(s, y, ids, LENGTH_M)
    assert np.all(var < 1e-20)
    vr = variance_ratio((s, y, ids), _rounds(0.2, 8, seed=2), LENGTH_M)
    assert vr.median < 1e-12 and vr.fraction_in_range == 0.0


def test_variance_ratio_recovers_the_ratio_of_spreads() -> None:
    twice = variance_ratio(_rounds(0.4, 200, seed=3), _rounds(0.2, 200, seed=4), LENGTH_M)
    assert twice.median == pytest.approx(4.0, rel=0.25)
    same = variance_ratio(_rounds(0.2, 200, seed=5), _rounds(0.2, 200, seed=6), LENGTH_M)
    assert same.median == pytest.approx(1.0, rel=0.25)
    assert same.fraction_in_range == 1.0


def test_one_round_is_refused_with_the_fix() -> None:
    s, y, ids = _rounds(0.1, 1, seed=0)
    with pytest.raises(ValueError, match="at least 2 rounds"):
        lap_variance(s, y, ids, LENGTH_M)


class _Band:
    """A fit stand-in with mean 0 and σ 1 everywhere (what fraction_in_band reads)."""

    periodic = True
    track_length_m = LENGTH_M
    band_z = 2.576

    def predict(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros(s.size), np.ones(s.size)


def test_fraction_in_band_counts_points_inside_z_sigma() -> None:
    y = np.array([0.0, 2.5, -2.57, 2.6, -3.0])
    assert fraction_in_band(_Band(), np.arange(5.0) * 600.0, y) == pytest.approx(0.6)  # type: ignore[arg-type]
