import numpy as np
import pytest

from workers.cli.main import main
from workers.human.csvio import HEADER, parse_drives, read_drives, write_drives
from workers.human.profiles import STEADY
from workers.human.synth import record_session


@pytest.fixture(scope="module")
def drives():
    return record_session(STEADY, practice_rounds=1, rounds=1, seed=3)


@pytest.fixture(scope="module")
def text(drives):
    return write_drives(drives)


def test_round_trip_is_exact(drives, tmp_path):
    path = tmp_path / "d.csv"
    write_drives(drives, path)
    back = read_drives(path)
    assert len(back) == len(drives)
    for a, b in zip(drives, back, strict=True):
        assert (a.driver, a.source, a.track, a.layout, a.layout_seed, a.round, a.practice) == (
            b.driver, b.source, b.track, b.layout, b.layout_seed, b.round, b.practice
        )  # fmt: skip
        for col in a.samples:
            assert np.array_equal(a[col], b[col]), col


def test_header_documents_units(text):
    assert text.splitlines()[0] == ",".join(HEADER)
    assert {"t_s", "s_m", "D_m", "V_kmh", "heading_rad"} <= set(HEADER)


def edit(text, line, column, value):
    rows = [r.split(",") for r in text.splitlines()]
    rows[line - 1][HEADER.index(column)] = value
    return "\n".join(",".join(r) for r in rows) + "\n"


def drop_column(text, column):
    i = HEADER.index(column)
    return "\n".join(",".join(c for j, c in enumerate(r.split(",")) if j != i)
                     for r in text.splitlines())  # fmt: skip


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda t: drop_column(t, "V_kmh"), r"line 1: missing columns \['V_kmh'\]"),
        (lambda t: t.replace("torque", "torque,brake", 1), r"line 1: unknown columns \['brake'\]"),
        (lambda t: edit(t, 5, "D_m", "nan"), "line 5: column D_m is nan"),
        (lambda t: edit(t, 7, "t_s", "0.0"), "line 7: time t_s does not increase"),
        (lambda t: t.replace(",0.1,", ",0.1,", 1), None),  # untouched: accepted
        (lambda t: edit(t, 9, "D_m", "6.5"), "line 9: D_m 6.5 is off the road"),
        (lambda t: edit(t, 9, "V_kmh", "130.0"), "line 9: V_kmh 130.0 is outside 0-100 km/h"),
        (lambda t: edit(t, 4, "track", "monza"), "line 4: track 'monza' does not exist"),
        (lambda t: edit(t, 4, "layout", "zigzag"), "line 4: layout 'zigzag' does not exist"),
        (lambda t: edit(t, 6, "steering", "1.5"), "line 6: steering 1.5 is outside"),
        (lambda t: edit(t, 6, "x_m", "900.0"), r"line 6: x_m, y_m lie .* m from where"),
        (lambda t: edit(t, 3, "V_kmh", "fast"), "line 3: column V_kmh is not a number"),
        (lambda t: "", "the file is empty"),
    ],
)
def test_bad_files_are_refused_with_line_and_problem(text, mutate, match):
    bad = mutate(text)
    if match is None:
        assert parse_drives(bad)
        return
    with pytest.raises(ValueError, match=match):
        parse_drives(bad)


def test_sampling_rate_far_from_10_hz_is_refused(drives):
    d = drives[0]
    slow = d.__class__(**{**d.__dict__, "samples": {**d.samples, "t_s": d["t_s"] * 2.0}})
    with pytest.raises(ValueError, match=r"far from 0\.1 s"):
        parse_drives(write_drives([slow]))


def test_a_refused_import_stores_nothing(text, tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text(edit(text, 12, "D_m", "nan"))
    store = tmp_path / "store"
    assert main(["demos", "import", str(bad), "--out", str(store)]) == 2
    err = capsys.readouterr().err
    assert "line 12: column D_m is nan" in err and "Traceback" not in err
    assert not store.exists() or not any(store.iterdir())
    good = tmp_path / "good.csv"
    good.write_text(text)
    assert main(["demos", "import", str(good), "--out", str(store)]) == 0
    assert len(read_drives(store)) == 2


def test_cli_synth_export_plot(tmp_path):
    out = tmp_path / "demos"
    args = ["demos", "synth", "--out", str(out), "--participants", "2", "--rounds", "1",
            "--practice", "1", "--track", "gen314", "--layout", "gaussian",
            "--layout-seed", "2"]  # fmt: skip
    assert main(args) == 0
    assert (out / "expert.json").exists() and len(read_drives(out)) == 4
    csv = tmp_path / "expert.csv"
    assert main(["demos", "export", str(out), "--out", str(csv), "--driver", "expert",
                 "--no-practice"]) == 0  # fmt: skip
    assert [d.round for d in read_drives(csv)] == [2]
    png = tmp_path / "expert.png"
    assert main(["demos", "plot", str(out), "--out", str(png), "--driver", "expert"]) == 0
    assert png.read_bytes()[:4] == b"\x89PNG"
