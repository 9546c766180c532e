"""The job queue, in the database: enqueue, atomic claim, heartbeat, cancel, retry, requeue.

The database is the single source of truth; workers (local processes or Ray tasks) only
ever change a job they own, i.e. one that is `running` with their `worker_id`. A worker that
lost a job (it was requeued after a missed heartbeat and claimed by someone else) finds out
on its next heartbeat and stops, so two workers never both finish one job.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from datetime import timedelta
from typing import Any

from sqlalchemy import exists, or_, select, update
from sqlalchemy.orm import Session, aliased

from db.engine import Database
from db.models import TERMINAL_STATUSES, Event, Job, Run, utcnow

DEFAULT_MAX_ATTEMPTS = 3
# Log lines kept on the job row (the rest is the worker's own business).
LOG_TAIL_CHARS = 16_000


class JobStateError(Exception):
    """The job is not in a state that allows the operation (the API answers 409)."""


@dataclass(frozen=True)
class Claimed:
    id: int
    kind: str
    params: dict[str, Any]
    attempts: int
    run_id: int | None


@dataclass(frozen=True)
class HeartbeatReply:
    owned: bool  # False: the job was taken away (requeued, finished); stop at once.
    cancel: bool  # True: someone asked to cancel; stop soon and report cancelled.


def job_event(job: Job, **extra: Any) -> Event:
    data: dict[str, Any] = {
        "id": job.id,
        "kind": job.kind,
        "status": job.status,
        "progress": job.progress,
        "message": job.message,
        "attempts": job.attempts,
    }
    data.update(extra)
    return Event(topic="job", job_id=job.id, run_id=job.run_id, data=data)


def _emit(session: Session, job_id: int) -> None:
    job = session.get(Job, job_id, populate_existing=True)
    if job is not None:
        session.add(job_event(job))


def _sync_run_status(session: Session, job_id: int) -> None:
    """A training run's status follows its job's (one run, one training job)."""
    job = session.get(Job, job_id)
    if job is None or job.run_id is None or job.kind != "train":
        return
    session.execute(update(Run).where(Run.id == job.run_id).values(status=job.status))
    session.add(Event(topic="run", run_id=job.run_id, job_id=job.id, data={"status": job.status}))


def enqueue(
    session: Session,
    kind: str,
    params: dict[str, Any],
    *,
    priority: int = 0,
    max_attempts: int = DEFAULT_MAX_ATTEMPTS,
    after_job_id: int | None = None,
    run_id: int | None = None,
) -> Job:
    """Add a job inside the caller's transaction (so it commits with whatever it belongs to)."""
    job = Job(
        kind=kind,
        params=params,
        priority=priority,
        max_attempts=max_attempts,
        after_job_id=after_job_id,
        run_id=run_id,
        status="queued",
        progress=0.0,
        message="",
        attempts=0,
        cancel_requested=False,
        error="",
        log_tail="",
        result={},
    )
    session.add(job)
    session.flush()
    session.add(job_event(job))
    return job


def claim(db: Database, worker_id: str, kinds: Sequence[str] | None = None) -> Claimed | None:
    """Take the next runnable job, or None. One UPDATE ... RETURNING: atomic everywhere.

    On SQLite the write transaction holds the database lock from BEGIN, so two claimers
    serialise; elsewhere the `status = 'queued'` re-check in the UPDATE makes a lost race
    return no row, and we try the next candidate.
    """
    candidate = aliased(Job)
    parent = aliased(Job)
    dependency_done = exists(
        select(parent.id).where(parent.id == candidate.after_job_id, parent.status == "succeeded")
    )
    pick = select(candidate.id).where(
        candidate.status == "queued",
        or_(candidate.after_job_id.is_(None), dependency_done),
    )
    if kinds is not None:
        pick = pick.where(candidate.kind.in_(list(kinds)))
    pick = pick.order_by(candidate.priority, candidate.id).limit(1)
    for _ in range(5):
        now = utcnow()
        with db.write() as s:
            row = s.execute(
                update(Job)
                .where(Job.id == pick.scalar_subquery(), Job.status == "queued")
                .values(
                    status="running",
                    worker_id=worker_id,
                    attempts=Job.attempts + 1,
                    heartbeat_at=now,
                    started_at=now,
                    updated_at=now,
                    cancel_requested=False,
                    error="",
                )
                .returning(Job.id, Job.kind, Job.params, Job.attempts, Job.run_id)
            ).first()
            if row is None:
                # Nothing queued, or another claimer won the race (non-SQLite): look again
                # only if something is still queued.
                still = s.scalar(pick)
                if still is None:
                    return None
                continue
            _emit(s, row.id)
            _sync_run_status(s, row.id)
            return Claimed(
                id=row.id,
                kind=row.kind,
                params=row.params,
                attempts=row.attempts,
                run_id=row.run_id,
            )
    return None


def _owned(job_id: int, worker_id: str) -> Any:
    return (Job.id == job_id) & (Job.status == "running") & (Job.worker_id == worker_id)


def heartbeat(
    db: Database,
    job_id: int,
    worker_id: str,
    *,
    progress: float | None = None,
    message: str | None = None,
    log_tail: str | None = None,
    emit: bool = False,
) -> HeartbeatReply:
    values: dict[str, Any] = {"heartbeat_at": utcnow()}
    if progress is not None:
        values["progress"] = min(max(float(progress), 0.0), 1.0)
    if message is not None:
        values["message"] = message[:2000]
    if log_tail is not None:
        values["log_tail"] = log_tail[-LOG_TAIL_CHARS:]
    with db.write() as s:
        row = s.execute(
            update(Job)
            .where(_owned(job_id, worker_id))
            .values(**values)
            .returning(Job.cancel_requested)
        ).first()
        if row is None:
            return HeartbeatReply(owned=False, cancel=False)
        if emit:
            _emit(s, job_id)
        return HeartbeatReply(owned=True, cancel=bool(row.cancel_requested))


def is_owned(session: Session, job_id: int, worker_id: str) -> bool:
    return session.scalar(select(Job.id).where(_owned(job_id, worker_id))) is not None


def finish_in(
    session: Session,
    job_id: int,
    worker_id: str,
    status: str,
    *,
    error: str = "",
    result: dict[str, Any] | None = None,
    log_tail: str | None = None,
) -> bool:
    """Mark an owned job terminal inside the caller's transaction; False if not owned."""
    if status not in TERMINAL_STATUSES:
        raise ValueError(f"finish status must be one of {TERMINAL_STATUSES}, not {status!r}")
    now = utcnow()
    values: dict[str, Any] = {
        "status": status,
        "finished_at": now,
        "heartbeat_at": now,
        "error": error[-LOG_TAIL_CHARS:],
        "cancel_requested": False,
    }
    if status == "succeeded":
        values["progress"] = 1.0
    if result is not None:
        values["result"] = result
    if log_tail is not None:
        values["log_tail"] = log_tail[-LOG_TAIL_CHARS:]
    done = session.execute(
        update(Job).where(_owned(job_id, worker_id)).values(**values).returning(Job.id)
    ).first()
    if done is None:
        return False
    _emit(session, job_id)
    _sync_run_status(session, job_id)
    return True


def finish(
    db: Database,
    job_id: int,
    worker_id: str,
    status: str,
    *,
    error: str = "",
    result: dict[str, Any] | None = None,
    log_tail: str | None = None,
) -> bool:
    with db.write() as s:
        return finish_in(
            s, job_id, worker_id, status, error=error, result=result, log_tail=log_tail
        )


def release(
    db: Database, job_id: int, worker_id: str, reason: str, log_tail: str | None = None
) -> bool:
    """Give an owned job back to the queue (clean shutdown): it does not use up an attempt."""
    values: dict[str, Any] = {
        "status": "queued",
        "worker_id": None,
        "attempts": Job.attempts - 1,
        "message": reason,
    }
    if log_tail is not None:
        values["log_tail"] = log_tail[-LOG_TAIL_CHARS:]
    with db.write() as s:
        done = s.execute(
            update(Job).where(_owned(job_id, worker_id)).values(**values).returning(Job.id)
        ).first()
        if done is None:
            return False
        _emit(s, job_id)
        _sync_run_status(s, job_id)
        return True


def request_cancel(session: Session, job_id: int) -> Job:
    """Queued: cancelled now. Running: flagged; its worker stops within a heartbeat."""
    job = session.get(Job, job_id)
    if job is None:
        raise LookupError(f"job {job_id} not found")
    if job.status in TERMINAL_STATUSES:
        raise JobStateError(f"job {job_id} is already {job.status}")
    if job.status == "queued":
        job.status = "cancelled"
        job.finished_at = utcnow()
    else:
        job.cancel_requested = True
    session.flush()
    session.add(job_event(job))
    _sync_run_status(session, job_id)
    return job


def retry(session: Session, job_id: int, extra_attempts: int = DEFAULT_MAX_ATTEMPTS) -> Job:
    """Queue a failed or cancelled job again, with a fresh budget of attempts."""
    job = session.get(Job, job_id)
    if job is None:
        raise LookupError(f"job {job_id} not found")
    if job.status not in ("failed", "cancelled"):
        raise JobStateError(
            f"only failed or cancelled jobs can be retried; job {job_id} is {job.status}"
        )
    job.status = "queued"
    job.worker_id = None
    job.error = ""
    job.progress = 0.0
    job.cancel_requested = False
    job.finished_at = None
    job.max_attempts = job.attempts + extra_attempts
    session.flush()
    session.add(job_event(job))
    _sync_run_status(session, job_id)
    return job


def requeue_stale(db: Database, timeout_s: float) -> dict[str, list[int]]:
    """Jobs whose worker stopped heartbeating: requeue while attempts remain, else fail.

    Also fails queued jobs whose dependency failed or was cancelled, so nothing waits forever.
    """
    cutoff = utcnow() - timedelta(seconds=timeout_s)
    out: dict[str, list[int]] = {"requeued": [], "failed": []}
    with db.write() as s:
        stale = s.scalars(
            select(Job).where(Job.status == "running", Job.heartbeat_at < cutoff)
        ).all()
        for job in stale:
            lost = f"worker {job.worker_id} stopped heartbeating (attempt {job.attempts})"
            job.worker_id = None
            if job.attempts < job.max_attempts:
                job.status = "queued"
                job.message = lost + "; requeued"
                out["requeued"].append(job.id)
            else:
                job.status = "failed"
                job.error = lost + f"; gave up after {job.attempts} attempts"
                job.finished_at = utcnow()
                out["failed"].append(job.id)
        parent = aliased(Job)
        orphans = s.scalars(
            select(Job)
            .join(parent, parent.id == Job.after_job_id)
            .where(Job.status == "queued", parent.status.in_(("failed", "cancelled")))
        ).all()
        for job in orphans:
            job.status = "failed"
            job.error = f"dependency job {job.after_job_id} did not succeed"
            job.finished_at = utcnow()
            out["failed"].append(job.id)
        s.flush()
        for job in [*stale, *orphans]:
            s.add(job_event(job))
            _sync_run_status(s, job.id)
    return out


def prune_events(db: Database, keep: int = 200_000) -> int:
    """Keep the newest `keep` events: SSE resume works within that window."""
    with db.write() as s:
        newest = s.scalar(select(Event.id).order_by(Event.id.desc()).limit(1))
        if newest is None or newest <= keep:
            return 0
        from sqlalchemy import delete

        res = s.execute(delete(Event).where(Event.id <= newest - keep))
        return int(res.rowcount or 0)  # type: ignore[attr-defined]
