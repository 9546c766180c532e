"""ArcLengthGP: 99 % coverage, seam, estimator conventions, refusals, exact agreement."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.exceptions import NotFittedError
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import ConstantKernel, RationalQuadratic, WhiteKernel

from tests.gp.synthetic import SyntheticRounds, synthetic_rounds
from workers.gp import ArcLengthGP, DriverGP
from workers.gp.threads import single_blas_thread


@pytest.mark.parametrize("fixture", ["expert_fit", "expert_fit_hetero"])
def test_99_percent_coverage_on_the_default_expert(
    fixture: str, request: pytest.FixtureRequest, expert: SyntheticRounds
) -> None:
    fit: DriverGP = request.getfixturevalue(fixture)
    for gp, y in ((fit.D_, expert.D_m), (fit.V_, expert.V_kmh)):
        assert gp.coverage_ >= 0.99
        assert gp.noise_inflation_ >= 1.0
        # Recomputed from predict(): the reported coverage is what predict gives.
        mean, std = gp.predict(expert.s_m)
        assert np.mean(np.abs(y - mean) <= 2.576 * std) >= 0.99
        assert gp.grid_s_m_.shape == gp.mean_.shape == gp.std_.shape == (4700,)
        assert np.all(np.diff(gp.grid_s_m_) == pytest.approx(1.0))


def test_heteroscedastic_band_is_narrower_on_straights(
    expert_fit: DriverGP, expert_fit_hetero: DriverGP
) -> None:
    assert np.median(expert_fit_hetero.D_.std_) < 0.6 * np.median(expert_fit.D_.std_)


def test_fit_returns_self_and_learned_attributes(expert_fit: DriverGP) -> None:
    gp = expert_fit.D_
    assert isinstance(gp, ArcLengthGP)
    assert 5.0 < gp.length_scale_m_ < 500.0
    assert gp.noise_level_ > 0.0
    assert gp.kernel_.k2.noise_level == pytest.approx(np.exp(gp.theta_[3]))
    mean, std = gp.predict(gp.grid_s_m_)
    np.testing.assert_array_equal(mean, gp.mean_)
    np.testing.assert_allclose(std, gp.std_, rtol=1e-12)
    # Latent std is below the predictive std everywhere.
    assert np.all(gp.predict(gp.grid_s_m_, return_latent=True)[1] < std)


def test_predict_before_fit_raises() -> None:
    with pytest.raises(NotFittedError):
        ArcLengthGP(4700.0).predict([1.0, 2.0])
    with pytest.raises(NotFittedError):
        ArcLengthGP(4700.0).sample_paths(3)
    with pytest.raises(NotFittedError):
        DriverGP(4700.0).sample_paths(3)


def test_lap_seam_is_periodic(short_track: SyntheticRounds) -> None:
    """Rotating the start line must not change the fit (beyond window placement)."""
    r = short_track
    length = r.track_length_m
    base = ArcLengthGP(length, name="D").fit(r.s_m, r.D_m, r.round_ids)
    shift_m = 437.0
    rotated = ArcLengthGP(length, name="D").fit((r.s_m + shift_m) % length, r.D_m, r.round_ids)
    m0, sd0 = base.predict(base.grid_s_m_)
    m1, sd1 = rotated.predict((base.grid_s_m_ + shift_m) % length)
    assert np.max(np.abs(m0 - m1)) < 0.05
    assert np.max(np.abs(sd0 - sd1) / sd0) < 0.05
    # Continuous across the seam: the last grid point is as close to the first as neighbours.
    jump = abs(base.mean_[0] - base.mean_[-1])
    assert jump <= 3.0 * np.max(np.abs(np.diff(base.mean_))) + 1e-9
    # Stations past the lap wrap.
    np.testing.assert_allclose(base.predict([length + 10.0])[0], base.predict([10.0])[0])


def test_too_little_data_is_refused(expert: SyntheticRounds) -> None:
    one_round = expert.round_ids == 1
    with pytest.raises(ValueError, match="at least 2 non-practice rounds"):
        ArcLengthGP(4700.0).fit(
            expert.s_m[one_round], expert.D_m[one_round], expert.round_ids[one_round]
        )
    few = np.array([10.0, 20.0, 30.0, 15.0, 25.0])
    with pytest.raises(ValueError, match="at least 20 are needed"):
        ArcLengthGP(4700.0).fit(few, np.arange(5.0), np.array([1, 1, 1, 2, 2]))
    with pytest.raises(ValueError, match="same length"):
        ArcLengthGP(4700.0).fit(few, np.arange(4.0), np.array([1, 1, 1, 2, 2]))
    with pytest.raises(ValueError, match="noise="):
        ArcLengthGP(4700.0, noise="other").fit(expert.s_m, expert.D_m, expert.round_ids)  # type: ignore[arg-type]


def test_matches_exact_sklearn_on_a_short_stretch() -> None:
    """Same points, same kernel, same start: within the issue's tolerances."""
    r = synthetic_rounds(4700.0, n_rounds=8, seed=5).stretch(0.0, 400.0)
    rng = np.random.default_rng(0)
    idx = np.sort(rng.choice(r.s_m.size, 700, replace=False))
    s, y, rid = r.s_m[idx], r.D_m[idx], r.round_ids[idx]
    fast = ArcLengthGP(400.0, name="D", periodic=False, window_m=150.0).fit(s, y, rid)
    kernel = ConstantKernel(1.0, (1e-3, 1e3)) * RationalQuadratic(
        50.0, 1.0, length_scale_bounds=(1.0, 1e4), alpha_bounds=(1e-3, 1e3)
    ) + WhiteKernel(0.1, (1e-6, 10.0))
    with single_blas_thread():  # small matrices: BLAS threads only add contention
        exact = GaussianProcessRegressor(kernel, normalize_y=True).fit(s[:, None], y)
    grid = fast.grid_s_m_
    m_e, sd_e = exact.predict(grid[:, None], return_std=True)
    m_f, sd_f = fast.predict(grid, inflated=False)
    assert np.max(np.abs(m_f - m_e)) < 0.05
    assert np.max(np.abs(sd_f - sd_e) / sd_e) < 0.02


def test_a_gap_in_the_data_reverts_to_the_prior(short_track: SyntheticRounds) -> None:
    """Rounds that ended early leave stretches without data: the band widens there."""
    r = short_track
    keep = (r.s_m < 300.0) | (r.s_m > 800.0)
    gp = ArcLengthGP(r.track_length_m, name="V").fit(r.s_m[keep], r.V_kmh[keep], r.round_ids[keep])
    latent_sd = gp.predict(gp.grid_s_m_, return_latent=True)[1]
    in_gap = (gp.grid_s_m_ > 500.0) & (gp.grid_s_m_ < 600.0)
    with_data = (gp.grid_s_m_ > 850.0) & (gp.grid_s_m_ < 950.0)
    assert latent_sd[in_gap].min() > 5.0 * latent_sd[with_data].max()
    assert gp.std_[in_gap].min() > 1.5 * gp.std_[with_data].max()
    assert gp.coverage_ >= 0.99
    paths = gp.sample_paths(5, seed=0)
    lo, hi = gp.band()
    assert np.all((paths >= lo) & (paths <= hi))
