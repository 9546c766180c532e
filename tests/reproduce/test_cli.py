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
