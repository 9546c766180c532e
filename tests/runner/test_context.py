from __future__ import annotations

import pytest
from sqlalchemy import func, select

from backend.crud import create_experiment, create_run
from backend.schemas import RunIn
from db import Database, queue
from db.models import Event, MetricPoint, Run
from workers.runner.context import JobContext, JobLost


def _claimed_run(db: Database) -> tuple[queue.Claimed, int]:
    with db.write() as s:
        exp = create_experiment(s, "e")
        run, _ = create_run(s, exp.id, RunIn(name="r"))
        run_id = run.id
    claimed = queue.claim(db, "w")
    assert claimed is not None and claimed.run_id == run_id
    return claimed, run_id


def test_metrics_of_a_replayed_step_are_stored_once(db: Database) -> None:
    claimed, run_id = _claimed_run(db)
    ctx = JobContext(db, claimed, "w")
    assert ctx.record_metrics(512, {"loss": 1.0, "sps": 10.0}) == 2
    assert ctx.record_metrics(1024, {"loss": 0.5}) == 1
    assert ctx.record_metrics(512, {"loss": 9.0, "sps": 99.0}) == 0  # the replay after resume
    with db.read() as s:
        rows = s.execute(
            select(MetricPoint.step, MetricPoint.name, MetricPoint.value).order_by(
                MetricPoint.step, MetricPoint.name
            )
        ).all()
        assert [tuple(r) for r in rows] == [
            (512, "loss", 1.0),
            (512, "sps", 10.0),
            (1024, "loss", 0.5),
        ]
        run = s.get(Run, run_id)
        assert run is not None and run.last_step == 1024
        events = s.scalar(select(func.count()).where(Event.topic == "metrics"))
        assert events == 2  # no event for the ignored replay


def test_a_worker_that_lost_its_job_cannot_write(db: Database) -> None:
    claimed, _ = _claimed_run(db)
    ctx = JobContext(db, claimed, "w")
    queue.requeue_stale(db, timeout_s=-1)  # as if the heartbeat had stopped
    with pytest.raises(JobLost):
        ctx.record_metrics(512, {"loss": 1.0})
    assert ctx.should_stop()
    with db.read() as s:
        assert s.scalar(select(func.count()).select_from(MetricPoint)) == 0
