"""The look-ahead benchmark's measures on made-up drives with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from workers.human.bench_lookahead import BIN_M, session_measures, speed_profile, t_interval
from workers.human.drive import COLUMNS, Drive

LAP_M = 100.0


def _drive(v_kmh: float, rnd: int, practice: bool = False, **meta: str) -> Drive:
    s = np.arange(0.0, LAP_M, 1.0) + (rnd - 1) * LAP_M
    samples = {c: np.zeros(len(s)) for c in COLUMNS}
    samples["s_m"], samples["V_kmh"] = s, np.full(len(s), v_kmh)
    return Drive("paper", "paper17", "p", "synthetic", rnd, samples, practice, meta=meta)


def test_profile_is_the_mean_over_recorded_rounds_per_bin() -> None:
    drives = [_drive(10.0, 1, practice=True), _drive(60.0, 2), _drive(80.0, 3)]
    prof = speed_profile(drives, LAP_M)
    assert len(prof) == math.ceil(LAP_M / BIN_M)
    np.testing.assert_allclose(prof, 70.0)  # the practice round is left out
    m = session_measures(drives, LAP_M)
    assert m["mean_speed_kmh"] == pytest.approx(70.0) and not m["collision"]
    assert m["rounds_completed"] == 3
    m = session_measures([_drive(60.0, 1), _drive(50.0, 2, end_reason="collision")], LAP_M)
    assert m["collision"] and m["rounds_completed"] == 1


def test_t_interval_over_seeds() -> None:
    iv = t_interval([1.0, 2.0, 3.0])
    half = 4.302652729911275 / math.sqrt(3)  # t(0.975, 2) x sd 1 / sqrt(n)
    assert iv["mean"] == 2.0 and iv["n"] == 3
    assert iv["low"] == pytest.approx(2.0 - half) and iv["high"] == pytest.approx(2.0 + half)
    assert t_interval([5.0])["low"] is None and t_interval([])["n"] == 0
