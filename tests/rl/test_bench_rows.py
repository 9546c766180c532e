"""The README's per-seed benchmark rows come from the committed benchmark files."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from workers.rl import bench_rows

REPO = Path(__file__).resolve().parents[2]
PRETRAINED = REPO / "workers" / "rl" / "pretrained"
FASTER = "bench_det_gaussian_shaped_3seeds_2026-12-17"
# (label in the README, committed benchmark folder, the validated policies' rows)
COMMITTED = (
    ("stochastic reward + mixture", "bench_two_stage_shaped_3seeds_2026-12-16", False),
    ("600 m sensor", "bench_fov_long_3seeds_2026-12-16", False),
    ("look-ahead features", "bench_fov_lookahead_3seeds_2026-12-16", False),
    ("single Gaussian", "bench_ablations_2026-12-17/single_gaussian", False),
    ("fixed batch", "bench_ablations_2026-12-17/fixed_batch", False),
    ("no RSI", "bench_ablations_2026-12-17/no_rsi", False),
    ("end of the run", FASTER, False),
    ("best validated", FASTER, True),
    ("end of the run", "bench_annealed_3seeds_2026-12-22", False),
    ("end of the run", "bench_alone_3seeds_2026-12-22", False),
    ("intent, end of the run", "bench_intent_3seeds_2026-12-22", False),
    ("lag, end of the run", "bench_lag_3seeds_2026-12-23", False),
    ("lag, best validated", "bench_lag_3seeds_2026-12-23", True),
    ("curriculum, end of the run", "bench_curriculum_3seeds_2026-12-25", False),
    ("band, end of the run", "bench_band_3seeds_2026-12-25", False),
    ("band, best validated", "bench_band_3seeds_2026-12-25", True),
    ("band without the ramp", "bench_band_3seeds_2026-12-25/no-ramp-seed-1", False),
)


@pytest.mark.parametrize(("label", "folder", "validated"), COMMITTED)
def test_the_readme_rows_are_the_committed_runs(label: str, folder: str, validated: bool) -> None:
    readme = (REPO / "README.md").read_text()
    rows = bench_rows.rows(label, PRETRAINED / folder, validated)
    assert len(rows) in (2, 4, 6)  # 1, 2 or 3 seeds x 2 modes
    for row in rows:
        assert row in readme, row


def _run(folder: Path, seed: int, switch: float | None) -> None:
    folder.mkdir(parents=True)
    bench = {"minutes": 28.04, "env_steps": 720_000, "meta": {"seed": str(seed)},
             "stage_switch": None if switch is None else {"minutes": switch}}  # fmt: skip
    agent = {"kind": "agent", "rounds_completed": 7, "collisions": 0, "D_in_band_hetero": 0.5,
             "V_in_band_hetero": 0.25, "speed_bias_kmh": -1.26, "D_var_ratio_median": 0.3,
             "V_var_ratio_median": 1.0, "c2st_accuracy": 1.0, "score": 0.4321,
             "rank": 6}  # fmt: skip
    card = [
        {"driver": "participant-1 (held-out session)", "kind": "expert-heldout"},
        {**agent, "driver": "agent (deterministic)", "rank": 7},
        {**agent, "driver": "agent (stochastic)"},
    ]
    (folder / "bench.json").write_text(json.dumps(bench))
    (folder / "scorecard.json").write_text(json.dumps(card))


def test_validated_rows_come_from_the_best_point(tmp_path: Path) -> None:
    run = tmp_path / "b"
    _run(run, 4, 8.0)
    bench = json.loads((run / "bench.json").read_text())
    bench["best_point"] = {"minutes": 24.05, "env_steps": 2_410_000}
    (run / "bench.json").write_text(json.dumps(bench))
    with pytest.raises(ValueError, match=r"scorecard_validated\.json is missing"):
        bench_rows.rows("x", run, validated=True)
    (run / "scorecard_validated.json").write_text((run / "scorecard.json").read_text())
    row = bench_rows.rows("x", run, validated=True)[0]
    assert row.startswith("| x, seed 4 | stochastic | 24.1 | 2.41 M | 8.00 | 7 |"), row
    # The best point was the end: the bench wrote no second scorecard, bench.json has it.
    (run / "scorecard_validated.json").unlink()
    bench["scorecard_validated"] = json.loads((run / "scorecard.json").read_text())
    bench["best_point"] = {"minutes": 28.04, "env_steps": 720_000}
    (run / "bench.json").write_text(json.dumps(bench))
    row = bench_rows.rows("x", run, validated=True)[0]
    assert row.startswith("| x, seed 4 | stochastic | 28.0 | 0.72 M | 8.00 | 7 |"), row


def test_rows_of_a_seeds_folder_in_seed_order(tmp_path: Path, capsys) -> None:
    _run(tmp_path / "b" / "seed-10", 10, None)
    _run(tmp_path / "b" / "seed-2", 2, 18.5)
    assert bench_rows.main(["x", str(tmp_path / "b")]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == bench_rows.HEADER and lines[1].count("---") == 15
    assert lines[2] == (
        "| x, seed 2 | stochastic | 28.0 | 0.72 M | 18.50 | 7 | 0 | 50.0 % | 25.0 % | -1.3 "
        "| 0.30 | 1.00 | 100.0 % | 0.432 | 6 |"
    )
    assert lines[3].startswith("| x, seed 2 | deterministic |") and lines[3].endswith("| 7 |")
    assert lines[4].startswith("| x, seed 10 | stochastic | 28.0 | 0.72 M | — |")


def test_the_mean_row_of_a_seeds_folder(tmp_path: Path, capsys) -> None:
    _run(tmp_path / "b" / "seed-1", 1, None)
    _run(tmp_path / "b" / "seed-2", 2, None)
    card = json.loads((tmp_path / "b" / "seed-2" / "scorecard.json").read_text())
    card[1].update(D_in_band_hetero=0.8, speed_bias_kmh=2.0, rank=3)  # the deterministic row
    (tmp_path / "b" / "seed-2" / "scorecard.json").write_text(json.dumps(card))
    assert bench_rows.main(["--mean", "x", str(tmp_path / "b")]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == bench_rows.MEAN_HEADER and lines[1].count("---") == 9
    assert lines[2] == (
        "| x | 2 | 7 | 0 | 65.0 % (50.0-80.0) | 25.0 % | +0.4 (-1.3 to +2.0) | 100.0 % "
        "| 5.0 (3.0-7.0) |"
    )


def test_bad_folders_are_one_line(tmp_path: Path, capsys) -> None:
    assert bench_rows.main(["x", str(tmp_path)]) == 2
    assert "no bench.json" in capsys.readouterr().err
    _run(tmp_path / "r", 1, None)
    (tmp_path / "r" / "scorecard.json").unlink()
    assert bench_rows.main(["x", str(tmp_path / "r")]) == 2
    assert "--no-scorecard" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        bench_rows.main(["only-a-label"])
    assert "LABEL DIR" in capsys.readouterr().err
