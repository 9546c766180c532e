"""Sample paths: inside the 99 % band everywhere, reproducible, spread like the band."""

from __future__ import annotations

import numpy as np
import pytest

from tests.gp.synthetic import SyntheticRounds
from workers.gp import ArcLengthGP, DriverGP


def _inside(gp: ArcLengthGP, paths: np.ndarray) -> np.ndarray:
    lo, hi = gp.band()
    return np.all((paths >= lo) & (paths <= hi), axis=1)


def test_samples_inside_the_band_and_reproducible(expert_fit: DriverGP) -> None:
    d1, v1 = expert_fit.sample_paths(100, seed=7)
    d2, v2 = expert_fit.sample_paths(100, seed=7)
    d3, _ = expert_fit.sample_paths(100, seed=8)
    assert d1.shape == v1.shape == (100, expert_fit.D_.grid_s_m_.size)
    assert _inside(expert_fit.D_, d1).all()
    assert _inside(expert_fit.V_, v1).all()
    np.testing.assert_array_equal(d1, d2)
    np.testing.assert_array_equal(v1, v2)
    assert not np.allclose(d1, d3)
    # Predictive paths spread over the band like new rounds would (truncation narrows a bit).
    ratio = np.median(d1.std(axis=0) / expert_fit.D_.std_)
    assert 0.7 < ratio < 1.1
    # Continuous: no jumps at chunk joins larger than the largest in-chunk steps.
    steps = np.abs(np.diff(d1, axis=1))
    assert steps.max() < 1.0


def test_latent_samples_hug_the_mean(expert_fit_hetero: DriverGP) -> None:
    gp = expert_fit_hetero.V_
    paths = gp.sample_paths(20, seed=1, kind="latent")
    assert _inside(gp, paths).all()
    latent_sd = gp.predict(gp.grid_s_m_, return_latent=True)[1]
    assert np.median(paths.std(axis=0)) < 2.0 * np.median(latent_sd)


def test_short_single_window_track_joins_the_seam(short_track: SyntheticRounds) -> None:
    r = short_track
    gp = ArcLengthGP(r.track_length_m, name="V", window_m=2000.0).fit(r.s_m, r.V_kmh, r.round_ids)
    assert gp.layout().n_windows == 1
    paths = gp.sample_paths(10, seed=0)
    assert _inside(gp, paths).all()
    seam = np.abs(paths[:, 0] - paths[:, -1])
    assert seam.max() < 5.0 * np.abs(np.diff(paths, axis=1)).max()


def test_bad_sample_requests() -> None:
    gp = ArcLengthGP(100.0)
    with pytest.raises(Exception, match="not fitted"):
        gp.sample_paths(1)
