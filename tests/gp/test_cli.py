"""`drivelab gp fit/plot/compare` through the project CLI."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.gp.helpers import rounds_to_drives
from tests.gp.synthetic import synthetic_rounds
from workers.cli.main import main
from workers.gp import DriverGP


def test_plot_writes_figure_4_and_5(expert_fit: DriverGP, tmp_path: Path) -> None:
    fit_path = tmp_path / "expert.npz"
    expert_fit.save(str(fit_path))
    assert main(["gp", "plot", str(fit_path), "--out", str(tmp_path), "--samples", "20"]) == 0
    for name in ("expert_fig4_gp.png", "expert_fig5_samples.png"):
        png = tmp_path / name
        assert png.is_file() and png.read_bytes()[:4] == b"\x89PNG"


def test_compare_writes_json(expert_fit: DriverGP, tmp_path: Path) -> None:
    fit_path = tmp_path / "expert.npz"
    expert_fit.save(str(fit_path))
    out = tmp_path / "cmp.json"
    args = ["gp", "compare", str(fit_path), str(fit_path), "--out", str(out), "--stride", "50"]
    assert main(args) == 0
    assert out.is_file()


def test_user_errors_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["gp", "plot", str(tmp_path / "missing.npz")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["gp", "fit", str(tmp_path / "nothing"), "--out", str(tmp_path / "x.npz")]) == 2


def test_fit_from_csv_folder(tmp_path: Path) -> None:
    from workers.human.csvio import write_drives
    from workers.sim import get_track

    length = get_track("paper").length_m
    r = synthetic_rounds(length, n_rounds=4, seed=11)
    drives = rounds_to_drives(r, practice_rounds=1, with_positions=True)
    folder = tmp_path / "demos"
    folder.mkdir()
    write_drives(drives[:2], folder / "a.csv")
    write_drives(drives[2:], folder / "b.csv")
    out = tmp_path / "fit.npz"
    # The track length comes from the drives' track.
    assert main(["gp", "fit", str(folder), "--out", str(out)]) == 0
    fit = DriverGP.load(str(out))
    assert fit.D_.n_rounds_ == 3
    assert fit.D_.track_length_m == pytest.approx(length)
    assert main(["gp", "fit", str(folder / "a.csv"), "--out", str(out)]) == 2  # one round only
