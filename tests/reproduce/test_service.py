"""The service executor: the runs it queues train what the local executor trains, a
service that is named but not there is the user's mistake, and every drive it queues ends
as one outcome, failed or measured, in the plan's order."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from workers.errors import UserError
from workers.jobs.params import RunConfig
from workers.reproduce.plan import EvalSpec, build_plan, train_config_dict
from workers.reproduce.profiles import PAPER, QUICK
from workers.reproduce.results import StudyResults, TrainingOutcome
from workers.reproduce.service import ServiceExecutor, Target, discover, run_payload
from workers.rl.config import TrainConfig


def test_queued_runs_train_the_local_config() -> None:
    plan = build_plan(PAPER)
    for spec in plan.runnable_trainings():
        body = run_payload(plan, spec, gp_fit_id=7)
        assert body["name"] == spec.id and body["gp_fit_id"] == 7
        rc = RunConfig.model_validate(body["config"])  # what the API checks (422 otherwise)
        served = TrainConfig.from_dict(rc.learner_options(body["seed"])).to_dict()
        local = TrainConfig.from_dict(train_config_dict(plan, spec)).to_dict()
        served.pop("checkpoint_every_updates")  # the service's own checkpoint cadence
        local.pop("checkpoint_every_updates")
        assert served == local, spec.id


def test_a_named_service_must_answer(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DRIVELAB_API_URL", raising=False)
    with pytest.raises(UserError, match="--local"):
        discover("http://127.0.0.1:9", None)  # the discard port: nothing serves HTTP there


class FakeBar:
    def set_postfix_str(self, *_a: Any, **_k: Any) -> None: ...
    def update(self, _n: float) -> None: ...
    def close(self) -> None: ...


class FakeService:
    """The service's answers for four drives: one whose training never ran, one the API
    refuses, one whose job fails, and one that drives two rounds."""

    def __init__(self) -> None:
        self.posted: list[dict[str, Any]] = []

    def call(self, method: str, path: str, body: Any = None) -> Any:
        if method == "POST":
            self.posted.append(body)
            if body.get("track") == "nowhere":
                raise UserError("POST /api/runs/3/evaluations: HTTP 422: track")
            return {"id": 10 + len(self.posted), "job_id": 20 + len(self.posted)}
        if path.startswith("/api/jobs/"):
            jid = int(path.rsplit("/", 1)[1])
            return {"id": jid, "status": "failed" if jid == 22 else "succeeded", "error": "boom"}
        if path == "/api/evaluations/13":
            band = {"D_in_band": 0.9, "barricades_total": 1, "barricades": [{"hit": False}]}
            return {"similarity": {"band": band}, "agent_gp_fit_id": None}
        if path.startswith("/api/drives?run_id=3"):
            return {"items": [{"id": k, "evaluation_id": 13} for k in (1, 2)] + [{"id": 9}]}
        if path.startswith("/api/drives/"):
            return {"columns": {"s_m": [0.0, 5.0, 10.0], "D_m": [1.0] * 3, "V_kmh": [80.0] * 3}}
        raise AssertionError(f"unexpected {method} {path}")


def test_the_service_executor_records_every_drive_in_the_plans_order(tmp_path: Path) -> None:
    plan = build_plan(QUICK)
    plan.evaluations = [
        EvalSpec("missing-s1", "deterministic", 1, "evaluate"),
        EvalSpec("stochastic-s1", "deterministic", 1, "generalize", "nowhere", "gaussian", 0),
        EvalSpec("stochastic-s1", "stochastic", 1, "generalize", "gen314", "gaussian", 0),
        EvalSpec("stochastic-s1", "deterministic", 2, "generalize", "gen314", "clusters", 1),
    ]
    ex = ServiceExecutor(plan, Target("http://x", "t"), lambda *_a: FakeBar(), tmp_path)
    ex.api = FakeService()  # type: ignore[assignment]
    ex.runs = {"stochastic-s1": 3}
    r = StudyResults(plan.profile.to_dict(), plan.to_dict(), "service")
    r.trainings["stochastic-s1"] = TrainingOutcome("stochastic-s1", "run:3", 1, 1.0, run_id=3)
    ex.evaluate_stage(r, "generalize")
    ex.evaluate_stage(r, "evaluate")
    by_id = {e.id: e for e in r.evaluations}
    assert [s.id for s in plan.evaluations if s.stage == "generalize"] == [
        e.id for e in r.evaluations[:3]
    ]
    refused, failed, drove = (by_id[s.id] for s in plan.evaluations[1:])
    assert "HTTP 422" in (refused.error or "") and refused.summary == {}
    assert failed.error == "job 22 failed: boom" and failed.layout == "gaussian"
    assert drove.error is None and (drove.track, drove.layout, drove.layout_seed) == (
        "gen314", "clusters", 1)  # fmt: skip
    assert drove.summary == {"D_in_band": 0.9, "barricades_total": 1}
    assert drove.barricades == [{"hit": False}] and drove.trace is not None
    assert sorted(set(drove.trace["round"].tolist())) == [0, 1]  # its two drives, not #9
    assert by_id["missing-s1.deterministic.own"].error == "training missing-s1 did not finish"
    assert all(b["human_band"] is False for b in ex.api.posted)  # the quick profile's
