from __future__ import annotations

import threading

import pytest
from sqlalchemy import select

from db import Database, queue
from db.models import Event, Job

LOCK_WAIT_S = 20.0  # a generous bound: a claim that skips the locked row takes milliseconds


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


def test_enqueue_many_queues_each_job_with_its_event_in_order(db: Database) -> None:
    with db.write() as s:
        ids = [job.id for job in queue.enqueue_many(s, "k", [{"n": n} for n in range(5)])]
    assert ids == sorted(ids) and len(set(ids)) == 5
    with db.read() as s:
        jobs = s.scalars(select(Job).order_by(Job.id)).all()
        events = s.scalars(select(Event).order_by(Event.id)).all()
    assert [(j.id, j.params, j.status, j.attempts) for j in jobs] == [
        (i, {"n": n}, "queued", 0) for n, i in enumerate(ids)
    ]
    assert [(e.job_id, e.data["status"]) for e in events] == [(i, "queued") for i in ids]
    # They are claimed in the order they were queued, like jobs queued one by one.
    assert [queue.claim(db, "w").id for _ in ids] == ids  # type: ignore[union-attr]


def test_a_claimer_skips_the_job_another_claimer_holds_locked(db: Database) -> None:
    """Claimers take different jobs at once (PostgreSQL: `FOR UPDATE SKIP LOCKED`) rather
    than queueing on the next job's row lock. SQLite serialises writers, so there the
    second claim waits its turn and takes the next job."""
    a, b = _enqueue(db), _enqueue(db)
    if db.engine.dialect.name != "postgresql":
        assert [queue.claim(db, "w1").id, queue.claim(db, "w2").id] == [a, b]  # type: ignore[union-attr]
        return
    got: list[queue.Claimed | None] = []
    with db.write() as s:
        # Another claimer's transaction, still open, holding the first job's row.
        s.execute(select(Job.id).where(Job.id == a).with_for_update())
        # Without SKIP LOCKED the claim would wait for this transaction to end.
        t = threading.Thread(target=lambda: got.append(queue.claim(db, "w2")), daemon=True)
        t.start()
        t.join(LOCK_WAIT_S)
        assert not t.is_alive(), "the claim waited on the row another claimer holds"
    [claimed] = got
    assert claimed is not None and claimed.id == b
    assert _job(db, a).status == "queued"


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
