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
