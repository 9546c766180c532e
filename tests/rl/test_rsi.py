"""Reference state initialisation from expert drives."""

from __future__ import annotations

import numpy as np
import pytest

from workers.human.drive import COLUMNS, Drive
from workers.rl.rsi import ReferenceStateSampler


def _drive(lap_offset_m: float, practice: bool = False) -> Drive:
    n = 50
    s = lap_offset_m + np.linspace(0.0, 98.0, n)
    samples = {c: np.zeros(n) for c in COLUMNS}
    samples.update(s_m=s, D_m=np.full(n, 2.5), heading_rad=np.full(n, 0.3), V_kmh=np.full(n, 80.0))
    return Drive("t", "l", "expert", "synthetic", 1, samples, practice=practice)


def test_samples_come_from_the_expert_and_speed_is_uniform() -> None:
    drives = [_drive(0.0), _drive(100.0), _drive(0.0, practice=True)]
    # the road heads 0.1 rad everywhere: the relative heading is 0.3 − 0.1
    rsi = ReferenceStateSampler.from_drives(drives, 100.0, road_heading_fn=lambda s: s * 0 + 0.1)
    assert rsi.station_m.size == 100  # practice left out
    assert np.all((rsi.station_m >= 0) & (rsi.station_m < 100.0))  # stations within the lap
    out = rsi.sample(5000, np.random.default_rng(0))
    np.testing.assert_allclose(out["track_position_m"], 2.5)
    np.testing.assert_allclose(out["heading_rad"], 0.2)
    v = out["speed_kmh"]
    assert v.min() >= 30.0 and v.max() <= 90.0
    assert abs(v.mean() - 60.0) < 1.0 and abs(v.std() - 60.0 / np.sqrt(12)) < 0.6


def test_rsi_refuses_empty_input() -> None:
    with pytest.raises(ValueError, match="non-practice"):
        ReferenceStateSampler.from_drives([_drive(0.0, practice=True)], 100.0)


def test_expert_speed_mode_starts_at_the_experts_speed_at_that_station() -> None:
    # A lap of 100 m on a 1 m grid: the expert drives 20 km/h on its first half, 80 after.
    stations = np.array([10.0, 30.0, 60.0, 90.0])
    rsi = ReferenceStateSampler(stations, np.zeros(4), None, (30.0, 90.0), 100.0)
    speed = np.where(np.arange(100) < 50, 20.0, 80.0)
    rsi.use_expert_speed(1.0, speed, 100.0)
    out = rsi.sample(4000, np.random.default_rng(1))
    slow = out["station_m"] < 50.0
    assert slow.any() and (~slow).any()
    v_slow, v_fast = out["speed_kmh"][slow], out["speed_kmh"][~slow]
    # within ±15 % of the expert's speed there, not U(30, 90)
    assert v_slow.min() >= 17.0 - 1e-9 and v_slow.max() <= 23.0 + 1e-9
    assert v_fast.min() >= 68.0 - 1e-9 and v_fast.max() <= 92.0 + 1e-9
    assert abs(v_slow.mean() - 20.0) < 0.3 and v_slow.std() > 1.0  # jittered, centred
    with pytest.raises(ValueError, match="speed profile"):
        rsi.use_expert_speed(0.0, speed, 100.0)


def test_uniform_mode_draws_what_it_always_drew() -> None:
    # The paper's mode must not change the random stream (resumed runs stay bit-identical).
    rsi = ReferenceStateSampler(np.arange(10.0), np.zeros(10), None, (30.0, 90.0), 100.0)
    rng = np.random.default_rng(7)
    out = rsi.sample(8, np.random.default_rng(7))
    idx = rng.integers(0, 10, size=8)
    np.testing.assert_array_equal(out["station_m"], np.arange(10.0)[idx])
    np.testing.assert_array_equal(out["speed_kmh"], rng.uniform(30.0, 90.0, size=8))
