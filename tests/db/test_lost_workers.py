"""A worker that dies: its attempt counts, and a training run follows its job's status."""

from __future__ import annotations

from db import Database, queue
from db.models import Job, JobLog, Run
from tests.db.fixtures import make_run


def _train_job(db: Database, max_attempts: int = 2) -> tuple[int, int]:
    run_id = make_run(db, "lost")
    with db.write() as s:
        job = queue.enqueue(
            s, "train", {"run_id": run_id}, run_id=run_id, max_attempts=max_attempts
        )
        s.get(Run, run_id).job_id = job.id  # type: ignore[union-attr]
        return run_id, job.id


def _state(db: Database, run_id: int, job_id: int) -> tuple[str, str, int]:
    with db.read() as s:
        job, run = s.get(Job, job_id), s.get(Run, run_id)
        assert job is not None and run is not None
        return job.status, run.status, job.attempts


def test_a_crash_uses_up_an_attempt_and_the_run_follows(db: Database) -> None:
    run_id, job_id = _train_job(db, max_attempts=2)
    for attempt in (1, 2):
        claimed = queue.claim(db, f"w{attempt}")
        assert claimed is not None and claimed.id == job_id
        assert _state(db, run_id, job_id) == ("running", "running", attempt)
        queue.heartbeat(db, job_id, f"w{attempt}", log_tail=f"log of attempt {attempt}")
        changed = queue.release_workers(db, [f"w{attempt}"], "worker died", crashed=True)
        assert changed == [job_id]
    # Two crashes, two attempts: failed, and so is its run (not "running" forever).
    status, run_status, attempts = _state(db, run_id, job_id)
    assert (status, run_status, attempts) == ("failed", "failed", 2)
    assert queue.claim(db, "w3") is None
    with db.read() as s:
        logs = s.query(JobLog).filter_by(job_id=job_id).order_by(JobLog.attempt).all()
        assert [(g.attempt, g.outcome, g.text) for g in logs] == [
            (1, "lost", "log of attempt 1"),
            (2, "lost", "log of attempt 2"),
        ]


def test_a_clean_stop_gives_the_attempt_back_and_requeues_the_run(db: Database) -> None:
    run_id, job_id = _train_job(db)
    assert queue.claim(db, "w") is not None
    assert queue.release_workers(db, ["w"], "pool stopped", crashed=False) == [job_id]
    assert _state(db, run_id, job_id) == ("queued", "queued", 0)


def test_a_lost_ray_task_requeues_the_job_and_its_run(db: Database) -> None:
    run_id, job_id = _train_job(db, max_attempts=1)
    assert queue.claim(db, "ray:1") is not None
    assert queue.requeue_lost(db, job_id, "someone-else", "task died") == "gone"
    assert queue.requeue_lost(db, job_id, "ray:1", "task died") == "failed"
    assert _state(db, run_id, job_id) == ("failed", "failed", 1)


def test_a_missed_heartbeat_requeues_the_run_too(db: Database) -> None:
    run_id, job_id = _train_job(db)
    assert queue.claim(db, "w") is not None
    assert queue.requeue_stale(db, -1.0)["requeued"] == [job_id]
    assert _state(db, run_id, job_id) == ("queued", "queued", 1)
