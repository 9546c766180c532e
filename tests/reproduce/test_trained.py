"""`drivelab reproduce --trained ID=CHECKPOINT` and `--jobs N`: given trainings are checked
against the training they replace and not trained again; evaluations side by side give the
outcomes that one at a time gives, in the plan's order."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from workers.cli.main import main
from workers.errors import UserError
from workers.reproduce.local import LocalExecutor
from workers.reproduce.plan import EvalSpec, build_plan
from workers.reproduce.profiles import COMPARE, QUICK
from workers.reproduce.progress import silent
from workers.reproduce.results import StudyResults, TrainingOutcome
from workers.reproduce.trained import given_trainings, parse_trained
from workers.rl.checkpoint import policy_from_config, save_checkpoint
from workers.rl.config import TrainConfig

COMMAND = "python -m workers.rl.bench --seed 2 --preset two-stage-shaped"


def flat_band(track: str) -> dict[str, Any]:
    import workers.sim as sim

    length = float(sim.get_track(track).length_m)
    n = int(np.ceil(length / 5.0))
    return {"grid_step_m": 5.0, "track_length_m": length, "D_mean": np.full(n, 3.0),
            "D_std": np.ones(n), "V_mean": np.full(n, 55.0), "V_std": np.full(n, 5.0),
            "source": "checkpoint"}  # fmt: skip


def checkpoint(
    path: Path, mode: str, policy: str, seed: int, hidden=(600, 600), weights: bool = False
) -> Path:
    """A checkpoint as the bench writes one; `weights`: untrained ones, to drive with
    (the checks of a given training read only its config and counts)."""
    config = TrainConfig.from_dict({"reward": {"mode": mode}, "policy": policy, "seed": seed,
                                    "hidden_sizes": list(hidden), "num_envs": 4})  # fmt: skip
    state = {
        "config": config.to_dict(),
        "model": policy_from_config(config).state_dict() if weights else {},
        "global_step": 870_000,
        "elapsed_s": 1686.0,
        "human_band": flat_band("paper"),
        "meta": {"command": COMMAND, "commit": "387a21d0000"},
    }
    return save_checkpoint(path, state)


def test_parse_trained_names_the_form() -> None:
    assert parse_trained(["stochastic-s1=a/b.pt"]) == {"stochastic-s1": Path("a/b.pt")}
    for bad in (["stochastic-s1"], ["=a.pt"], ["stochastic-s1="]):
        with pytest.raises(UserError, match="ID=CHECKPOINT"):
            parse_trained(bad)
    with pytest.raises(UserError, match="twice"):
        parse_trained(["x=a.pt", "x=b.pt"])


def test_a_given_checkpoint_must_be_the_training_it_replaces(tmp_path: Path) -> None:
    plan = build_plan(COMPARE)
    good = checkpoint(tmp_path / "s2.pt", "stochastic", "mdn", 2)
    out = given_trainings(plan, {"stochastic-s2": good})["stochastic-s2"]
    assert (out.checkpoint, out.steps, out.seconds) == (str(good), 870_000, 1686.0)
    assert COMMAND in out.source and "387a21d" in out.source and out.error is None
    with pytest.raises(UserError, match=r"no such training; choose from .*deterministic-s1"):
        given_trainings(plan, {"abl-gaussian-s3": good})
    with pytest.raises(UserError, match=r"reward mode 'stochastic', the study needs "
                                        r"'deterministic'.*policy 'mdn'"):  # fmt: skip
        given_trainings(plan, {"deterministic-s2": good})
    with pytest.raises(UserError, match="seed 2, the study needs 1"):
        given_trainings(plan, {"stochastic-s1": good})
    small = checkpoint(tmp_path / "small.pt", "stochastic", "mdn", 2, hidden=(16, 16))
    with pytest.raises(UserError, match="hidden_sizes"):
        given_trainings(plan, {"stochastic-s2": small})
    with pytest.raises(UserError, match="no checkpoint at"):
        given_trainings(plan, {"stochastic-s2": tmp_path / "missing.pt"})


def test_given_trainings_are_not_trained_again(tmp_path: Path, monkeypatch) -> None:
    plan = build_plan(COMPARE)
    given = given_trainings(plan, {"stochastic-s2": checkpoint(tmp_path / "s2.pt", "stochastic",
                                                                "mdn", 2)})  # fmt: skip
    ex = LocalExecutor(plan, tmp_path / "work", silent, given)
    trained: list[str] = []
    monkeypatch.setattr(ex, "train_one", lambda spec, bar: trained.append(spec.id) or None)
    results = StudyResults(plan.profile.to_dict(), plan.to_dict(), "local")
    ex.train_all(results)
    assert "stochastic-s2" not in trained and len(trained) == 17  # the other 17 trained
    assert results.trainings["stochastic-s2"] is given["stochastic-s2"]
    assert any("given (--trained)" in n and COMMAND in n for n in results.notes)


def test_the_cli_refuses_a_mismatched_checkpoint(tmp_path: Path, capsys) -> None:
    ck = checkpoint(tmp_path / "s1.pt", "stochastic", "mdn", 1)
    code = main(["reproduce", "--profile", "compare", "--out", str(tmp_path / "r"),
                 "--trained", f"deterministic-s1={ck}", "--no-progress"])  # fmt: skip
    assert code == 2
    err = capsys.readouterr().err
    assert "deterministic-s1" in err and "reward mode" in err and "Traceback" not in err
    assert main(["reproduce", "--profile", "quick", "--jobs", "0", "--local",
                 "--out", str(tmp_path / "q")]) == 2  # fmt: skip
    assert "--jobs 0" in capsys.readouterr().err


def test_side_by_side_evaluations_match_one_at_a_time(tmp_path: Path) -> None:
    plan = build_plan(QUICK)
    ck = checkpoint(tmp_path / "s1.pt", "stochastic", "mdn", 1, hidden=(16, 16), weights=True)
    results = StudyResults(plan.profile.to_dict(), plan.to_dict(), "local")
    results.trainings = {"stochastic-s1": TrainingOutcome("stochastic-s1", str(ck), 1, 1.0)}
    specs = [EvalSpec("stochastic-s1", m, 1, "evaluate") for m in ("deterministic", "stochastic")]
    specs.append(EvalSpec("missing-s9", "deterministic", 1, "evaluate"))
    plan.evaluations = specs

    def run(jobs: int) -> list:
        r = StudyResults(plan.profile.to_dict(), plan.to_dict(), "local")
        r.trainings = results.trainings
        LocalExecutor(plan, tmp_path / "work", silent, jobs=jobs).evaluate_stage(r, "evaluate")
        return r.evaluations

    one, two = run(1), run(2)
    assert [e.id for e in two] == [s.id for s in specs]  # the plan's order
    for a, b in zip(one, two, strict=True):
        assert a.error == b.error
        assert a.summary == b.summary
        if a.trace is not None:
            np.testing.assert_array_equal(a.trace["D"], b.trace["D"])
    assert one[0].summary["steps"] > 0 and "did not finish" in one[2].error
