"""The service executor: the runs it queues train what the local executor trains, and a
service that is named but not there is the user's mistake."""

from __future__ import annotations

import pytest

from workers.errors import UserError
from workers.jobs.params import RunConfig
from workers.reproduce.plan import build_plan, train_config_dict
from workers.reproduce.profiles import PAPER
from workers.reproduce.service import discover, run_payload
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
