"""A stopped local study goes on where it stopped (`drivelab reproduce` again, same --out):
finished trainings and drives are kept, an unfinished training resumes from its last
checkpoint to the same weights as an uninterrupted one, and only a whole study is final."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from tests.reproduce.fakes import fake_results
from tests.reproduce.test_cli import fake_figures
from tests.rl.test_real_sim import flat_reference
from workers.cli.main import main
from workers.errors import UserError
from workers.reproduce import profiles, report, resume
from workers.reproduce.plan import build_plan
from workers.reproduce.profiles import QUICK
from workers.reproduce.results import EvalOutcome, StudyResults, TrainingOutcome, drive_fields
from workers.reproduce.runner import STAGES, run_study

# The quick profile's chain at test size: two tiny trainings, a checkpoint every update.
TINY = dataclasses.replace(
    QUICK,
    total_steps=1024,
    fov_seeds=(),
    hidden_sizes=(32, 32),
    extra={"batch_size": 256, "minibatch_size": 256, "checkpoint_every_updates": 1},
)


@pytest.fixture(scope="module")
def demo_drives():
    from workers.human.profiles import STEADY
    from workers.human.synth import record_session

    return record_session(STEADY, practice_rounds=0, rounds=1, seed=3)


@pytest.fixture
def study(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, demo_drives):
    """The CLI on the TINY profile; demos and fit stand-ins that count their calls."""
    import workers.human.synth as synth
    import workers.pipeline.expert as pipeline_expert
    from workers.pipeline.expert import training_expert
    from workers.rl.config import TrainConfig

    monkeypatch.setenv("DRIVELAB_HOME", str(tmp_path / "home"))
    monkeypatch.setitem(profiles.PROFILES, "quick", TINY)
    monkeypatch.setattr(report, "all_figures", fake_figures)
    calls = {"synthesize": 0, "fit": 0}
    ref = flat_reference(tmp_path / "ref.npz")

    def synthesize(*args, **kwargs):
        calls["synthesize"] += 1
        return list(demo_drives)

    def build_expert(*args, **kwargs):
        calls["fit"] += 1
        return training_expert(TrainConfig(reference_path=str(ref)), tmp_path / "fit")

    monkeypatch.setattr(synth, "synthesize", synthesize)
    monkeypatch.setattr(pipeline_expert, "build_expert", build_expert)
    return calls


def _command(out: Path, *extra: str) -> list[str]:
    return ["reproduce", "--profile", "quick", "--out", str(out), "--local", "--no-progress",
            "--no-publish", *extra]  # fmt: skip


def _weights(path: Path) -> dict[str, torch.Tensor]:
    return torch.load(path, map_location="cpu", weights_only=False)["model"]


def _fake_drives(monkeypatch: pytest.MonkeyPatch, stop_after: int | None = None) -> list[str]:
    """Evaluations that only record their ids; the drive after `stop_after` is a Ctrl-C,
    the first one fails (an error the study records and goes on from)."""
    from workers.reproduce.local import LocalExecutor

    driven: list[str] = []

    def drive(self, spec, results) -> EvalOutcome:
        if stop_after is not None and len(driven) == stop_after:
            raise KeyboardInterrupt
        driven.append(spec.id)
        if stop_after is not None and len(driven) == 1:
            return EvalOutcome.failed(spec, "the worker died")
        s = {"barricades_total": 4, "barricades_passed": 4, "barricades_hit": 0,
             "barricades_missed": 0, "collisions": 0, "rounds_completed": 2}  # fmt: skip
        return EvalOutcome(**drive_fields(spec), summary=s, seconds=0.1)

    monkeypatch.setattr(LocalExecutor, "evaluate_one", drive)
    return driven


def test_a_stopped_study_goes_on_where_it_stopped(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, study, capsys: pytest.CaptureFixture[str]
) -> None:
    from workers.rl.train import Trainer

    out = tmp_path / "study"
    plan = build_plan(TINY)
    trainings = [t.id for t in plan.runnable_trainings()]
    assert len(trainings) == 2
    drives = [e.id for e in plan.runnable_evaluations()]

    # 1. Ctrl-C in the second training, after its second checkpoint.
    original_save = Trainer.save

    def save_then_stop(self, path=None):
        target = original_save(self, path)
        if path is None and self.out_dir.name == trainings[1] and self.update == 2:
            raise KeyboardInterrupt
        return target

    monkeypatch.setattr(Trainer, "save", save_then_stop)
    _fake_drives(monkeypatch)
    assert main(_command(out)) == 130
    stopped = resume.load_progress(out / "work")
    assert stopped is not None and list(stopped.trainings) == [trainings[0]]
    assert stopped.stage_seconds["train"] > 0  # the stopped stage's time so far is kept
    assert not (out / "results.json").exists()  # a study is final only when whole
    first = out / "work" / "runs" / trainings[0] / "checkpoints" / "last.pt"
    first_mtime = first.stat().st_mtime_ns

    # 2. Again: the first training is kept, the second goes on from update 2; Ctrl-C after
    # 3 drives, of which the first failed.
    monkeypatch.setattr(Trainer, "save", original_save)
    driven = _fake_drives(monkeypatch, stop_after=3)
    capsys.readouterr()
    assert main(_command(out)) == 130
    assert "going on with the stopped study (1 of 2 trainings and 0 of" in capsys.readouterr().err
    assert study == {"synthesize": 1, "fit": 1}  # demos and fit were not made again
    assert first.stat().st_mtime_ns == first_mtime
    rows = (out / "work" / "runs" / trainings[1] / "metrics.jsonl").read_text().splitlines()
    assert [json.loads(r)["update"] for r in rows] == [1, 2, 3, 4]  # resumed, not restarted
    assert driven == drives[:3]

    # 3. Again: only the failed drive and the undriven ones are driven.
    driven = _fake_drives(monkeypatch)
    assert main(_command(out)) == 0
    assert driven == [drives[0], *drives[3:]]
    done = StudyResults.load(out)
    assert [e.id for e in done.evaluations] == drives  # the plan's order, each once
    assert all(e.error is None for e in done.evaluations)
    assert set(done.stage_seconds) == set(STAGES)
    assert sum("resumed at" in n for n in done.notes) == 2
    assert resume.load_progress(out / "work") is None  # whole: the next run starts anew

    # The resumed training ends with the weights of one that was never stopped.
    again = tmp_path / "uninterrupted"
    _fake_drives(monkeypatch)
    assert main(_command(again)) == 0
    for tid in trainings:
        a = _weights(out / "work" / "runs" / tid / "checkpoints" / "last.pt")
        b = _weights(again / "work" / "runs" / tid / "checkpoints" / "last.pt")
        assert a.keys() == b.keys()
        for k in a:
            torch.testing.assert_close(a[k], b[k], rtol=0, atol=0)


def test_fresh_starts_over(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, study) -> None:
    out = tmp_path / "study"
    stopped = fake_results(TINY, seeds=(1,))
    stopped.plan = build_plan(TINY).to_dict()
    stopped.save(out / "work" / resume.PROGRESS_DIR)
    driven = _fake_drives(monkeypatch)
    assert main(_command(out, "--fresh")) == 0
    assert study == {"synthesize": 1, "fit": 1}
    assert driven == [e.id for e in build_plan(TINY).runnable_evaluations()]


def test_a_stopped_study_is_resumed_only_as_itself(tmp_path: Path) -> None:
    plan = build_plan(TINY)
    stopped = StudyResults(plan.profile.to_dict(), plan.to_dict(), "local")
    resume.check_resumable(stopped, plan, {}, tmp_path)  # the same study: fine
    other = build_plan(dataclasses.replace(TINY, total_steps=2048))
    with pytest.raises(UserError, match=r"another plan; give --profile quick .* --fresh"):
        resume.check_resumable(stopped, other, {}, tmp_path)
    given = {"stochastic-s1": TrainingOutcome("stochastic-s1", "a.pt", 1, 1.0, source="given")}
    with pytest.raises(UserError, match=r"other --trained checkpoints \(none\)"):
        resume.check_resumable(stopped, plan, given, tmp_path)
    stopped.trainings = dict(given)
    resume.check_resumable(stopped, plan, given, tmp_path)


def test_an_unreadable_progress_file_says_the_fix(tmp_path: Path) -> None:
    folder = tmp_path / "work" / resume.PROGRESS_DIR
    folder.mkdir(parents=True)
    (folder / "results.json").write_text("{not json")
    with pytest.raises(UserError, match="--fresh"):
        resume.load_progress(tmp_path / "work")


def test_run_study_adds_to_the_stopped_stage_times_and_persists() -> None:
    class Fake:
        name = "fake"

        def __init__(self) -> None:
            self.checkpoint = lambda: None

        def demos(self, results) -> None: ...
        def fit(self, results) -> None: ...

        def train_all(self, results) -> None:
            self.checkpoint()  # as after a finished training

        def evaluate_stage(self, results, stage) -> None: ...

    plan = build_plan(TINY)
    stopped = StudyResults(plan.profile.to_dict(), plan.to_dict(), "local")
    stopped.stage_seconds = {"demos": 10.0, "gp-fit": 5.0, "train": 100.0}
    saved: list[dict[str, float]] = []
    r = run_study(plan, Fake(), stopped, lambda res: saved.append(dict(res.stage_seconds)))
    assert r is stopped
    assert r.stage_seconds["train"] >= 100.0 and r.stage_seconds["demos"] >= 10.0
    assert set(r.stage_seconds) == set(STAGES)
    # once inside the training stage (its time so far), then after each of the 5 stages
    assert len(saved) == 6 and saved[1]["train"] >= 100.0
    assert np.isfinite(list(r.stage_seconds.values())).all()
