"""Similarity along s: zero (one for overlap) for identical fits, growing with a shift."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from tests.gp.synthetic import SyntheticRounds
from workers.gp import DriverGP, compare
from workers.gp.similarity import gaussian_curves


def test_identical_fits(expert_fit: DriverGP) -> None:
    result = compare(expert_fit, expert_fit)
    for name in ("D", "V"):
        v = result[name]
        assert v.mean_abs_dmean == 0.0
        assert v.mean_kl == pytest.approx(0.0, abs=1e-12)
        assert v.mean_w2 == 0.0
        assert v.mean_hellinger == pytest.approx(0.0, abs=1e-6)
        assert v.band_iou == pytest.approx(1.0)
        assert v.fraction_inside >= 0.99
        assert v.curves["kl"].shape == expert_fit.D_.grid_s_m_.shape
    json.dumps(result.to_dict(stride=10))


def test_shifted_fit_grows(short_track: SyntheticRounds) -> None:
    r = short_track
    human = DriverGP(r.track_length_m).fit_arrays(r.s_m, r.D_m, r.V_kmh, r.round_ids)
    results = []
    for shift in (0.3, 1.0, 3.0):
        agent = DriverGP(r.track_length_m).fit_arrays(
            r.s_m, r.D_m + shift, r.V_kmh + 3 * shift, r.round_ids
        )
        res = compare(human, agent)
        assert res["D"].mean_abs_dmean == pytest.approx(shift, rel=0.05)
        results.append(res)
    for before, after in itertools.pairwise(results):
        for name in ("D", "V"):
            b, a = before[name], after[name]
            assert a.mean_kl > b.mean_kl
            assert a.mean_w2 > b.mean_w2
            assert a.mean_hellinger > b.mean_hellinger
            assert a.band_iou < b.band_iou
            assert a.fraction_inside <= b.fraction_inside
    previous = results[-1]["D"]
    assert previous is not None and previous.fraction_inside < 0.5


def test_gaussian_formulas_against_numeric_integration() -> None:
    mu1, s1, mu2, s2 = 0.3, 0.8, -0.4, 1.3
    x = np.linspace(-15, 15, 200_001)
    p = np.exp(-0.5 * ((x - mu1) / s1) ** 2) / (s1 * np.sqrt(2 * np.pi))
    q = np.exp(-0.5 * ((x - mu2) / s2) ** 2) / (s2 * np.sqrt(2 * np.pi))
    dx = x[1] - x[0]
    kl = np.sum(p * np.log(p / q)) * dx
    hell = np.sqrt(1 - np.sum(np.sqrt(p * q)) * dx)
    c = gaussian_curves(np.array([mu1]), np.array([s1]), np.array([mu2]), np.array([s2]), 2.576)
    assert c["kl"][0] == pytest.approx(kl, rel=1e-6)
    assert c["hellinger"][0] == pytest.approx(hell, rel=1e-6)
    assert c["w2"][0] == pytest.approx(np.hypot(mu1 - mu2, s1 - s2))


def test_agent_points_argument_and_mixed_inputs(expert_fit: DriverGP) -> None:
    far = (np.array([100.0, 200.0]), np.array([50.0, 50.0]))
    res = compare(expert_fit.D_, expert_fit.D_, agent_points=far)
    assert res["D"].fraction_inside == 0.0
    assert res["D"].n_agent_points == 2
    with pytest.raises(ValueError, match="not a mix"):
        compare(expert_fit, expert_fit.D_)
