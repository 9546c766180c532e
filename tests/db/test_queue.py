from __future__ import annotations

import pytest
from sqlalchemy import select

from db import Database, queue
from db.models import Event, Job


def _enqueue(db: Database, kind: str = "k", **kw: object) -> int:
    with db.write() as s:
        return queue.enqueue(s, kind, {"x": 1}, **kw).id  # type: ignore[arg-type]


def _job(db: Database, job_id: int) -> Job:
    with db.read() as s:
        job = s.get(Job, job_id)
        assert job is not None
        return job


def test_claim_is_fifo_by_priority_and_exclusive(db: Database) -> None:
    a = _enqueue(db)
    b = _enqueue(db, priority=-1)
    first = queue.claim(db, "w1")
    second = queue.claim(db, "w2")
    assert first is not None and second is not None
    assert (first.id, second.id) == (b, a)
    assert queue.claim(db, "w3") is None
    assert _job(db, a).worker_id == "w2" and _job(db, a).attempts == 1


def test_claim_respects_kinds_and_dependencies(db: Database) -> None:
    a = _enqueue(db, "first")
    b = _enqueue(db, "second", after_job_id=a)
    assert queue.claim(db, "w", kinds=["second"]) is None  # waits for a
    got = queue.claim(db, "w", kinds=["first"])
    assert got is not None and got.id == a
    assert queue.finish(db, a, "w", "succeeded")
    got = queue.claim(db, "w")
    assert got is not None and got.id == b


def test_failed_dependency_fails_dependents(db: Database) -> None:
    a = _enqueue(db)
    b = _enqueue(db, after_job_id=a)
    assert queue.claim(db, "w") is not None
    queue.finish(db, a, "w", "failed", error="boom")
    queue.requeue_stale(db, 60)
    assert _job(db, b).status == "failed"
    assert "dependency" in _job(db, b).error


def test_heartbeat_progress_and_ownership(db: Database) -> None:
    a = _enqueue(db)
    assert queue.claim(db, "w") is not None
    reply = queue.heartbeat(db, a, "w", progress=0.5, message="half", emit=True)
    assert reply.owned and not reply.cancel
    assert _job(db, a).progress == 0.5
    assert not queue.heartbeat(db, a, "intruder").owned
    assert not queue.finish(db, a, "intruder", "succeeded")
    assert queue.finish(db, a, "w", "succeeded", result={"ok": True})
    job = _job(db, a)
    assert job.status == "succeeded" and job.progress == 1.0 and job.result == {"ok": True}
    # Finished jobs cannot be finished again.
    assert not queue.finish(db, a, "w", "failed")


def test_cancel_queued_and_running(db: Database) -> None:
    a = _enqueue(db)
    b = _enqueue(db)
    with db.write() as s:
        queue.request_cancel(s, b)
    assert _job(db, b).status == "cancelled"
    assert queue.claim(db, "w") is not None
    with db.write() as s:
        queue.request_cancel(s, a)
    assert _job(db, a).status == "running"
    assert queue.heartbeat(db, a, "w").cancel
    with db.write() as s, pytest.raises(queue.JobStateError):
        queue.request_cancel(s, b)
    with db.write() as s, pytest.raises(LookupError):
        queue.request_cancel(s, 999)


def test_retry_only_failed_or_cancelled(db: Database) -> None:
    a = _enqueue(db, max_attempts=1)
    assert queue.claim(db, "w") is not None
    with db.write() as s, pytest.raises(queue.JobStateError):
        queue.retry(s, a)
    queue.finish(db, a, "w", "failed", error="boom")
    with db.write() as s:
        queue.retry(s, a)
    job = _job(db, a)
    assert job.status == "queued" and job.error == "" and job.max_attempts == 1 + 3


def test_stale_jobs_requeue_until_attempts_run_out(db: Database) -> None:
    a = _enqueue(db, max_attempts=2)
    assert queue.claim(db, "w1") is not None
    assert queue.requeue_stale(db, timeout_s=60) == {"requeued": [], "failed": []}
    assert queue.requeue_stale(db, timeout_s=-1)["requeued"] == [a]
    # The old owner finds out it lost the job.
    assert not queue.heartbeat(db, a, "w1").owned
    got = queue.claim(db, "w2")
    assert got is not None and got.attempts == 2
    assert queue.requeue_stale(db, timeout_s=-1)["failed"] == [a]
    job = _job(db, a)
    assert job.status == "failed" and "gave up after 2 attempts" in job.error


def test_release_does_not_use_an_attempt(db: Database) -> None:
    a = _enqueue(db)
    assert queue.claim(db, "w") is not None
    assert queue.release(db, a, "w", "shutdown")
    job = _job(db, a)
    assert job.status == "queued" and job.attempts == 0


def test_every_change_is_an_event(db: Database) -> None:
    a = _enqueue(db)
    assert queue.claim(db, "w") is not None
    queue.finish(db, a, "w", "succeeded")
    with db.read() as s:
        statuses = [e.data["status"] for e in s.scalars(select(Event).order_by(Event.id))]
    assert statuses == ["queued", "running", "succeeded"]


def test_prune_keeps_the_newest_events(db: Database) -> None:
    for _ in range(5):
        _enqueue(db)
    assert queue.prune_events(db, keep=2) == 3
    with db.read() as s:
        ids = list(s.scalars(select(Event.id).order_by(Event.id)))
    assert ids == [4, 5]
    # Ids are never reused: the next event still comes after every id a client saw.
    _enqueue(db)
    with db.read() as s:
        assert s.scalar(select(Event.id).order_by(Event.id.desc()).limit(1)) == 6
