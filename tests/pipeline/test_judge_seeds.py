"""The judge over several seeds (`workers.pipeline.judge_seeds`): each seed's references and
evaluation, the mean and range per driver, and the paired agent − participant gaps."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from workers.pipeline import judge_seeds as cli
from workers.pipeline.references import DriverRun

# The judge's accuracy per (driver, seed), as a fake judge returns it.
ACCURACY = {
    "agent (deterministic)": {0: 0.90, 1: 0.95, 2: 0.85},
    "agent (stochastic)": {0: 0.99, 1: 0.97, 2: 0.98},
    "agent (calibrated)": {0: 0.91, 1: 0.88, 2: 0.86},
    "participant-1 (held-out session)": {0: 0.50, 1: 0.48, 2: 0.55},
    "participant-2": {0: 0.92, 1: 0.93, 2: 0.85},
    "baseline": {0: 1.0, 1: 1.0, 2: None},
}


def _run(driver: str, kind: str) -> DriverRun:
    s = np.arange(0.0, 200.0)
    return DriverRun(driver, kind, s, np.zeros(s.size, int), np.zeros(s.size), np.zeros(s.size))


def _fake(monkeypatch: pytest.MonkeyPatch, experts: dict[int, str]) -> dict[str, list]:
    seen: dict[str, list] = {"evaluations": [], "contexts": []}

    def evaluate_checkpoint(checkpoint, rounds, mode, seed, fit_gp=True, std_scale=1.0):
        seen["evaluations"].append((mode, seed, rounds, std_scale))
        trace = {k: np.zeros(10) for k in ("s", "station_in_lap", "D", "V", "steering",
                                           "torque")}  # fmt: skip
        result = SimpleNamespace(trace=trace, attempt=np.zeros(10, int), collisions=0,
                                 rounds_completed=rounds)  # fmt: skip
        return SimpleNamespace(result=result, track="paper", layout="paper17", layout_seed=None)

    def reference_context(track, layout, layout_seed, expert_seed, rounds):
        seen["contexts"].append((track, layout, layout_seed, expert_seed, rounds))
        refs = [_run("participant-1 (held-out session)", "expert-heldout"),
                _run("participant-2", "participant"), _run("baseline", "baseline"),
                _run("constant lane (D = +3 m)", "static")]  # fmt: skip
        return SimpleNamespace(expert_fit=_run(experts[expert_seed], "expert-heldout"),
                               reference_runs=refs, seed=expert_seed)  # fmt: skip

    monkeypatch.setattr("workers.pipeline.evaluation.evaluate_checkpoint", evaluate_checkpoint)
    monkeypatch.setattr("workers.pipeline.references.run_from_trace",
                        lambda trace, attempt, driver, c, r: _run(driver, "agent"))  # fmt: skip
    monkeypatch.setattr("workers.pipeline.scorecard.reference_context", reference_context)
    monkeypatch.setattr(cli, "judge", lambda run, ctx, seed: ACCURACY[run.driver][ctx.seed])
    return seen


def test_each_seed_has_its_references_and_its_evaluations(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    seen = _fake(monkeypatch, dict.fromkeys((0, 1, 2), "participant-1"))
    result = cli.measure(tmp_path / "agent.pt", 7, [0, 1, 2])
    assert seen["evaluations"] == [(m, s, 7, 1.0) for s in (0, 1, 2) for m in cli.MODES]
    assert seen["contexts"] == [("paper", "paper17", None, s, 7) for s in (0, 1, 2)]
    rows = {r["driver"]: r for r in result["rows"]}
    assert list(rows) == [d for d in ACCURACY if d != "agent (calibrated)"]  # no static row
    assert result["calibration"] is None
    det = rows["agent (deterministic)"]
    assert det["accuracy"] == [0.90, 0.95, 0.85]
    assert det["mean"] == pytest.approx(0.90) and (det["min"], det["max"]) == (0.85, 0.95)
    assert rows["baseline"]["mean"] is None  # a seed without enough windows: no mean
    pairs = {(p["agent"], p["participant"]): p for p in cli.paired(result)}
    assert list(pairs) == [("agent (deterministic)", "participant-2"),
                           ("agent (stochastic)", "participant-2")]  # fmt: skip
    gap = pairs["agent (deterministic)", "participant-2"]
    np.testing.assert_allclose(gap["diff"], [-0.02, 0.02, 0.0], atol=1e-12)
    assert gap["mean"] == pytest.approx(0.0, abs=1e-12)
    assert gap["seeds_no_better"] == 2  # at seeds 0 and 2 (a tie is no better)
    assert pairs["agent (stochastic)", "participant-2"]["seeds_no_better"] == 0


def test_the_calibrated_row_samples_with_the_scales_found_once_on_the_own_fit_session(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    seen = _fake(monkeypatch, dict.fromkeys((0, 1, 2), "participant-1"))
    fits = []

    def calibrate(checkpoint, expert_fit, rounds):
        fits.append(expert_fit.driver)
        return {"std_scale": (1.2, 0.5)}

    monkeypatch.setattr("workers.pipeline.texture.calibrate", calibrate)
    result = cli.measure(tmp_path / "agent.pt", 7, [1, 2], calibrated=True)
    assert fits == ["participant-1"] and result["calibration"] == {"std_scale": (1.2, 0.5)}
    # calibrated on the checkpoint's own expert (seed 0), then judged at seeds 1 and 2
    assert [c[3] for c in seen["contexts"]] == [0, 1, 2]
    assert [e for e in seen["evaluations"] if e[3] != 1.0] == [
        ("stochastic", 1, 7, (1.2, 0.5)), ("stochastic", 2, 7, (1.2, 0.5))]  # fmt: skip
    calibrated = next(r for r in result["rows"] if r["driver"] == "agent (calibrated)")
    assert calibrated["accuracy"] == [0.88, 0.86] and calibrated["kind"] == "agent"
    gaps = {(p["agent"], p["participant"]): p for p in cli.paired(result)}
    assert gaps["agent (calibrated)", "participant-2"]["seeds_no_better"] == 1


def test_a_seed_whose_expert_is_another_driver_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _fake(monkeypatch, {0: "participant-1", 1: "participant-2"})
    with pytest.raises(ValueError, match="expert chosen differs"):
        cli.measure(tmp_path / "agent.pt", 7, [0, 1])


def test_the_cli_prints_both_tables_and_refuses_bad_arguments(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    _fake(monkeypatch, dict.fromkeys((0, 1, 2), "participant-1"))
    (tmp_path / "agent.pt").write_bytes(b"")
    assert cli.main([str(tmp_path / "agent.pt")]) == 0
    out = capsys.readouterr().out
    assert "| agent (deterministic) | agent | 90.0 % | 95.0 % | 85.0 % | 90.0 % |" in out
    assert "| agent (deterministic) − participant-2 | -2.0 | +2.0 | +0.0 |" in out
    assert "| 2 of 3 |" in out
    for argv, message in ((["--seeds", "1", "1"], "distinct seeds"),
                          (["--rounds", "1"], "at least 2")):  # fmt: skip
        with pytest.raises(SystemExit):
            cli.main([str(tmp_path / "agent.pt"), *argv])
        assert message in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main([str(tmp_path / "missing.pt")])
    assert "no checkpoint at" in capsys.readouterr().err


REPO = Path(__file__).resolve().parents[2]
JUDGED = REPO / "workers" / "rl" / "pretrained" / "bench_band_3seeds_2026-12-25" / "judge_seeds"
# (label in the README, committed judge_seeds JSON)
README_ROWS = (
    ("shipped `agent.pt`", "shipped_agent"),
    ("intent fine-tune of `agent.pt`", "intent_finetune"),
    ("lag seed 1, best validated", "lag-seed-1-best"),
    ("curriculum seed 2", "curriculum-seed-2"),
    ("curriculum seed 3", "curriculum-seed-3"),
    ("curriculum control seed 1", "curriculum-control-seed-1"),
    ("band seed 1", "band-seed-1"),
    ("band seed 2", "band-seed-2"),
    ("band seed 3", "band-seed-3"),
)


def _readme_row(label: str, result: dict, mode: str) -> str:
    """The README's row of one agent mode: its judge per seed and mean, then its paired gap
    to participant-2 (mean and range, points) and the seeds where it is no better."""
    row = next(r for r in result["rows"] if r["driver"] == f"agent ({mode})")
    gap = next(p for p in cli.paired(result)
               if p["agent"] == row["driver"] and p["participant"] == "participant-2")  # fmt: skip
    cells = [label, mode, *(f"{100 * a:.1f} %" for a in row["accuracy"]),
             f"{100 * row['mean']:.1f} %",
             f"{100 * gap['mean']:+.1f} ({100 * gap['min']:+.1f} to {100 * gap['max']:+.1f})",
             f"{gap['seeds_no_better']} of {len(result['seeds'])}"]  # fmt: skip
    return "| " + " | ".join(cells) + " |"


@pytest.mark.parametrize(("label", "file"), README_ROWS)
def test_the_readme_judge_table_is_the_committed_runs(label: str, file: str) -> None:
    readme = (REPO / "README.md").read_text()
    result = json.loads((JUDGED / f"{file}.json").read_text())
    assert result["seeds"] == [0, 1, 2] and result["synthetic"]
    modes = [*cli.MODES, "calibrated"] if result.get("calibration") else list(cli.MODES)
    for mode in modes:
        row = _readme_row(label, result, mode)
        assert row in readme, row
    p2 = next(r for r in result["rows"] if r["driver"] == "participant-2")
    line = ("| participant-2 | — | " + " | ".join(f"{100 * a:.1f} %" for a in p2["accuracy"])
            + f" | {100 * p2['mean']:.1f} % |")  # fmt: skip
    assert line in readme, line


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_readme_calibrated_rows_are_the_committed_evaluations(seed: int) -> None:
    """`drivelab evaluate ... --mode stochastic --std-scale S,T --json` of each band seed:
    the scales are judge_seeds' (rounded), the row is the scorecard's stochastic one."""
    folder = JUDGED.parent
    ev = json.loads((folder / "calibrated" / f"seed-{seed}.json").read_text())
    found = json.loads((JUDGED / f"band-seed-{seed}.json").read_text())["calibration"]
    assert ev["std_scale"] == pytest.approx(found["std_scale"], abs=5e-5)
    r = next(x for x in ev["scorecard"] if x["driver"] == "agent (stochastic)")
    scales = ", ".join(f"{f:.4f}" for f in ev["std_scale"])
    cells = [f"band seed {seed}, calibrated ({scales})", str(r["rounds_completed"]),
             str(r["collisions"]), f"{100 * r['D_in_band_hetero']:.1f} %",
             f"{100 * r['V_in_band_hetero']:.1f} %", f"{r['speed_bias_kmh']:+.1f}",
             f"{r['D_var_ratio_median']:.2f}", f"{r['V_var_ratio_median']:.2f}",
             f"{100 * r['c2st_accuracy']:.1f} %", f"{r['score']:.3f}", str(r["rank"])]  # fmt: skip
    line = "| " + " | ".join(cells) + " |"
    assert line in (REPO / "README.md").read_text(), line
