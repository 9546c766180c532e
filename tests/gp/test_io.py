"""Save/load and bytes round trips reload bit-identical predictions and samples."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from workers.gp import ArcLengthGP, DriverGP, load_any


def test_arclength_round_trip(expert_fit_hetero: DriverGP, tmp_path: Path) -> None:
    gp = expert_fit_hetero.D_
    path = tmp_path / "d.npz"
    gp.save(str(path))
    back = ArcLengthGP.load(str(path))
    s = np.linspace(-5.0, 4800.0, 3001)
    for a, b in zip(gp.predict(s), back.predict(s), strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(gp.std_, back.std_)
    np.testing.assert_array_equal(gp.sample_paths(5, seed=3), back.sample_paths(5, seed=3))
    assert back.get_params() == gp.get_params()
    assert back.coverage_ == gp.coverage_
    again = ArcLengthGP.from_bytes(gp.to_bytes())
    np.testing.assert_array_equal(again.mean_, gp.mean_)
    assert isinstance(load_any(str(path)), ArcLengthGP)


def test_driver_round_trip(expert_fit: DriverGP, tmp_path: Path) -> None:
    blob = expert_fit.to_bytes()
    assert len(blob) < 1_000_000  # compact enough for a database row
    back = DriverGP.from_bytes(blob)
    for name in ("D", "V"):
        a, b = expert_fit.fits()[name], back.fits()[name]
        np.testing.assert_array_equal(
            a.predict(a.grid_s_m_ + 0.5)[1], b.predict(a.grid_s_m_ + 0.5)[1]
        )
        np.testing.assert_array_equal(a.mean_, b.mean_)
    for a, b in zip(expert_fit.sample_paths(4, 1), back.sample_paths(4, 1), strict=True):
        np.testing.assert_array_equal(a, b)
    path = tmp_path / "driver.npz"
    expert_fit.save(str(path))
    assert isinstance(load_any(str(path)), DriverGP)


def test_wrong_files_are_refused(expert_fit: DriverGP, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="not an ArcLengthGP"):
        ArcLengthGP.from_bytes(expert_fit.to_bytes())
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a drivelab GP file"):
        DriverGP.load(str(bad))
    with pytest.raises(ValueError, match="does not exist"):
        DriverGP.load(str(tmp_path / "missing.npz"))
