"""The classifier two-sample test: chance for one process, ~100 % for two different ones."""

from __future__ import annotations

import numpy as np
import pytest

from workers.errors import UserError
from workers.gp.judge import Trace, c2st, wilson_interval

LENGTH_M = 600.0


def _driver(wobble: float, rounds: int, seed: int) -> Trace:
    """Rounds at ~80 km/h (10 Hz): lane centre + a slow random wander of amplitude wobble."""
    rng = np.random.default_rng(seed)
    step = 80.0 / 3.6 / 10.0
    s1 = np.arange(0.0, LENGTH_M, step)
    s, ids, d, v, st, tq = [], [], [], [], [], []
    for r in range(rounds):
        w = np.convolve(rng.normal(0.0, 1.0, s1.size + 40), np.ones(40) / 40, "valid")[: s1.size]
        s.append(s1)
        ids.append(np.full(s1.size, r))
        d.append(3.0 + wobble * w * 6.0)
        v.append(80.0 + rng.normal(0.0, 1.0) + 0.3 * rng.normal(0.0, 1.0, s1.size))
        st.append(np.gradient(d[-1]) * 0.5 + 0.002 * rng.normal(0.0, 1.0, s1.size))
        tq.append(0.3 + 0.02 * rng.normal(0.0, 1.0, s1.size))
    cat = np.concatenate
    channels = {"D": cat(d), "V": cat(v), "steering": cat(st), "torque": cat(tq)}
    return Trace(cat(s), cat(ids), channels)


def test_the_same_driver_is_not_told_apart() -> None:
    res = c2st(_driver(0.1, 12, 1), _driver(0.1, 12, 2), _driver(0.1, 12, 3), LENGTH_M)
    assert res.ci95[0] <= 0.5 <= res.ci95[1]
    assert res.accuracy < 0.7
    assert res.channels == ("D", "V", "steering", "torque")


def test_a_wandering_driver_is_told_apart() -> None:
    res = c2st(_driver(0.6, 12, 1), _driver(0.1, 12, 2), _driver(0.1, 12, 3), LENGTH_M)
    assert res.accuracy > 0.9 and res.ci95[0] > 0.5


def test_only_shared_channels_are_used() -> None:
    a = _driver(0.1, 8, 1)
    a.channels = {"D": a.channels["D"], "V": a.channels["V"]}
    res = c2st(a, _driver(0.1, 8, 2), _driver(0.1, 8, 3), LENGTH_M)
    assert res.channels == ("D", "V")


def test_too_few_rounds_is_refused() -> None:
    with pytest.raises(ValueError, match="drive more rounds"):
        c2st(_driver(0.1, 1, 1), _driver(0.1, 8, 2), _driver(0.1, 8, 3), LENGTH_M)


def test_wilson_interval_matches_the_formula() -> None:
    lo, hi = wilson_interval(50, 100)
    assert lo == pytest.approx(0.4038, abs=1e-4) and hi == pytest.approx(0.5962, abs=1e-4)
    lo, hi = wilson_interval(100, 100)
    assert hi == 1.0 and lo == pytest.approx(0.9630, abs=1e-4)


def test_one_feature_tells_only_what_it_measures() -> None:
    """A torque 0.05 higher all along (its steps unchanged) is told by the window's mean,
    not by the size of its steps."""
    t = _driver(0.1, 12, 1)
    t.channels["torque"] = t.channels["torque"] + 0.05
    ref, base = _driver(0.1, 12, 2), _driver(0.1, 12, 3)
    by_mean = c2st(t, ref, base, LENGTH_M, channels=("torque",), features=("mean",))
    by_step = c2st(t, ref, base, LENGTH_M, channels=("torque",), features=("mean_abs_step",))
    assert by_mean.accuracy > 0.9 and by_step.accuracy < 0.7
    with pytest.raises(UserError, match="choose from mean, std"):
        c2st(t, ref, base, LENGTH_M, features=("median",))
