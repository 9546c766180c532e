import json

import numpy as np
import pytest

from workers.cli.main import main


def test_export_writes_geometry_in_metres(tmp_path):
    out = tmp_path / "paper.json"
    assert (
        main(["sim", "export", "--track", "paper", "--layout", "paper17", "--out", str(out)]) == 0
    )
    geo = json.loads(out.read_text())
    assert geo["units"] == "m" and len(geo["obstacles"]) == 17
    center, right, left = (np.array(geo[k]) for k in ("centerline", "right_edge", "left_edge"))
    width = np.hypot(*(right - left).T)
    assert np.allclose(width, 12.0, atol=1e-3)
    assert np.array(geo["obstacles"][0]["polygon"]).shape == (4, 2)
    assert len(center) * geo["step_m"] == pytest.approx(geo["length_m"], abs=geo["step_m"])


def test_render_writes_a_png(tmp_path):
    out = tmp_path / "gen.png"
    args = ["sim", "render", "--track", "gen314", "--layout", "clusters", "--layout-seed", "2"]
    assert main([*args, "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_names_are_one_line_errors(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["sim", "export", "--track", "imola", "--out", str(tmp_path / "x.json")])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "invalid choice: 'imola'" in err and "'gen314', 'paper'" in err
    assert "Traceback" not in err and not (tmp_path / "x.json").exists()


def test_track_and_layout_help_lists_the_choices(capsys):
    from workers.sim import LAYOUTS, TRACKS

    with pytest.raises(SystemExit):
        main(["sim", "render", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert f"one of {', '.join(sorted(TRACKS))}" in out
    assert f"one of {', '.join(sorted(LAYOUTS))}" in out


def test_render_with_a_drive_on_it(tmp_path):
    from workers.human.csvio import write_drives
    from workers.human.profiles import STEADY
    from workers.human.synth import record_session

    csv = tmp_path / "drive.csv"
    write_drives(record_session(STEADY, "gen314", "none", practice_rounds=0, rounds=1), csv)
    out = tmp_path / "with_drive.png"
    args = ["sim", "render", "--track", "gen314", "--layout", "none", "--drive", str(csv)]
    assert main([*args, "--out", str(out)]) == 0
    assert out.stat().st_size > 10_000
