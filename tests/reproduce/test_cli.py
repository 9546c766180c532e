"""`drivelab reproduce`: the plan, the user's mistakes, and (slow) the quick profile end to
end with its report."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.reproduce.fakes import fake_results
from workers.cli.main import main
from workers.reproduce import report


def fake_figures(results, folder: Path, rows) -> dict:
    (folder / "fig7_deterministic_agent.png").write_bytes(b"\x89PNG fake")
    return {"fig7": "fig7_deterministic_agent.png"}


REQUIRED = {"id", "paper_claim", "paper_value", "our_value", "interval", "command", "figure"}


def test_plan_prints_the_study(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["reproduce", "--profile", "paper", "--plan"]) == 0
    plan = json.loads(capsys.readouterr().out)
    assert plan["profile"]["name"] == "paper"
    assert any(t["group"] == "fov-long" for t in plan["trainings"])


def test_report_only_needs_results(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["reproduce", "--report-only", "--out", str(tmp_path / "none")]) == 2
    assert "run the study first" in capsys.readouterr().err


def test_report_only_rewrites_and_publishes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("DRIVELAB_HOME", str(tmp_path / "home"))
    # The figures are test_report's; here one stands in for them (drawing takes seconds).
    monkeypatch.setattr(report, "all_figures", fake_figures)
    out = tmp_path / "quick-run"
    fake_results(seeds=(1, 2)).save(out)
    assert main(["reproduce", "--report-only", "--out", str(out), "--json"]) == 0
    answer = json.loads(capsys.readouterr().out)
    assert Path(answer["report"]).is_file()
    published = Path(answer["published"])
    assert published == tmp_path / "home" / "reports" / "quick-run"
    assert (published / "report.html").is_file() and (published / "report.json").is_file()
    assert list(published.glob("*.png")) and not (published / "results.json").exists()


def _check_report(out: Path) -> dict:
    assert (out / "report.html").is_file()
    doc = json.loads((out / "report.json").read_text())
    assert doc["claims"] and all(set(c) >= REQUIRED for c in doc["claims"])
    for name in filter(None, doc["figures"].values()):
        assert (out / name).is_file()
    return doc


@pytest.mark.slow
def test_quick_profile_end_to_end(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The command the issue names, in-process (several minutes on 2 cores)."""
    monkeypatch.setenv("DRIVELAB_HOME", str(tmp_path / "home"))
    out = tmp_path / "quick"
    code = main(["reproduce", "--profile", "quick", "--out", str(out), "--local", "--no-progress"])
    assert code == 0
    doc = _check_report(out)
    assert set(doc["stage_seconds"]) == {"demos", "gp-fit", "train", "evaluate", "generalize"}
    assert not [t for t in doc["trainings"].values() if t["error"]]
    measured = [c for c in doc["claims"] if c["status"] == "measured"]
    assert {"det_speed_overestimate", "stoch_speed_overestimate"} <= {c["id"] for c in measured}
    assert doc["figures"]["fig7"] and doc["figures"]["fig10"]
    assert (tmp_path / "home" / "reports" / "quick" / "report.html").is_file()


def test_redo_drives_one_stage_again_in_place(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from workers.reproduce.local import LocalExecutor
    from workers.reproduce.results import EvalOutcome, StudyResults, drive_fields

    monkeypatch.setenv("DRIVELAB_HOME", str(tmp_path / "home"))
    monkeypatch.setattr(report, "all_figures", fake_figures)
    out = tmp_path / "study"
    r = fake_results(seeds=(1, 2))
    r.save(out)
    # The fake trainings' checkpoints (/x/...) do not exist: nothing can be driven.
    assert main(["reproduce", "--redo", "generalize", "--out", str(out), "--no-progress"]) == 2
    assert "checkpoints of" in capsys.readouterr().err  # and where they were looked for
    ckpt = tmp_path / "agent.pt"
    ckpt.write_bytes(b"stands in for a checkpoint")
    for t in r.trainings.values():
        t.checkpoint = str(ckpt)
    r.save(out)
    kept = [e.id for e in r.evaluations if e.stage != "generalize"]
    redone = sorted(e.id for e in r.evaluations if e.stage == "generalize")
    driven: list[str] = []

    def drive(self, spec, results) -> EvalOutcome:
        driven.append(spec.id)
        s = {"barricades_total": 4, "barricades_passed": 4, "barricades_hit": 0,
             "barricades_missed": 4, "collisions": 0}  # fmt: skip
        return EvalOutcome(**drive_fields(spec), summary=s, seconds=0.1)

    monkeypatch.setattr(LocalExecutor, "evaluate_one", drive)
    assert main(["reproduce", "--redo", "generalize", "--out", str(out), "--no-progress"]) == 0
    assert sorted(driven) == redone  # that stage only, each drive once
    again = StudyResults.load(out)
    assert [e.id for e in again.evaluations if e.stage != "generalize"] == kept
    assert sorted(e.id for e in again.evaluations if e.stage == "generalize") == redone
    assert any("--redo generalize" in note for note in again.notes)
    doc = json.loads((out / "report.json").read_text())
    claim = next(c for c in doc["claims"] if c["id"] == "gen_stochastic_avoids_all")
    assert claim["our_value"] == pytest.approx(0.5)  # 4 passed of the road's 8
    assert main(["reproduce", "--redo", "generalize", "--report-only", "--out", str(out)]) == 2
