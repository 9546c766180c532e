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

from sqlalchemy import exists, func, or_, select, update
from sqlalchemy.orm import Session, aliased

from db.engine import Database
from db.models import (
    TERMINAL_STATUSES,
    Evaluation,
    Event,
    GPFit,
    Job,
    JobLog,
    Run,
    Status,
    utcnow,
)

DEFAULT_MAX_ATTEMPTS = 3
# Job kinds whose product (a GP fit, an evaluation) is a row made when the job is queued.
PRODUCT_KINDS = ("gp-fit", "evaluate")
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


def _emit(session: Session, job_id: int) -> Job | None:
    """A `job` event with the job as it is now; the job, fresh (for `_sync_run_status`)."""
    job = session.get(Job, job_id, populate_existing=True)
    if job is not None:
        session.add(job_event(job))
    return job


def _emit_and_sync(session: Session, job_id: int) -> None:
    # One read of the job for both: on a server database each read is a round trip, and a
    # claim and a finish are a handful of them.
    _sync_run_status(session, job_id, _emit(session, job_id))


def _sync_run_status(session: Session, job_id: int, fresh: Job | None = None) -> None:
    """A training run's status follows its job's (one run, one training job).

    Every change of a job's status goes through here, whichever path made it (a finish, a
    cancel, a requeue after a missed heartbeat, a dead worker), so a run never stays
    "running" behind a queued or failed job.
    """
    job = fresh if fresh is not None else session.get(Job, job_id, populate_existing=True)
    if job is None:
        return
    if job.kind in PRODUCT_KINDS:
        # The fit or evaluation the job makes (its row exists from the moment it is queued).
        for table in (GPFit, Evaluation):
            session.execute(
                update(table)
                .where(table.job_id == job.id, table.status != job.status)
                .values(status=job.status)
            )
    if job.run_id is None or job.kind != "train":
        return
    run_status = session.scalar(select(Run.status).where(Run.id == job.run_id))
    if run_status is None or run_status == job.status:
        return
    session.execute(update(Run).where(Run.id == job.run_id).values(status=job.status))
    session.add(run_event(job.run_id, {"status": job.status}, job_id=job.id))


def run_event(run_id: int, changed: dict[str, Any], job_id: int | None = None) -> Event:
    """A `run` event: the run's id and what changed (field -> new value)."""
    data = {"run_id": run_id, "changed": sorted(changed), **changed}
    return Event(topic="run", run_id=run_id, job_id=job_id, data=data)


def _end_attempt(session: Session, job_id: int, outcome: str, text: str | None = None) -> None:
    """Keep the log of the attempt that just ended (each attempt's, not only the last)."""
    job = session.get(Job, job_id, populate_existing=True)
    if job is None:
        return
    serial = session.scalar(select(func.max(JobLog.attempt)).where(JobLog.job_id == job_id))
    session.add(
        JobLog(
            job_id=job_id,
            attempt=int(serial or 0) + 1,
            worker_id=job.worker_id,
            outcome=outcome,
            text=(job.log_tail if text is None else text)[-LOG_TAIL_CHARS:],
            ended_at=utcnow(),
        )
    )
    session.flush()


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
    job = enqueue_row(
        kind,
        params,
        priority=priority,
        max_attempts=max_attempts,
        after_job_id=after_job_id,
        run_id=run_id,
    )
    session.add(job)
    session.flush()
    session.add(job_event(job))
    return job


def enqueue_row(
    kind: str,
    params: dict[str, Any],
    *,
    priority: int = 0,
    max_attempts: int = DEFAULT_MAX_ATTEMPTS,
    after_job_id: int | None = None,
    run_id: int | None = None,
) -> Job:
    """A new queued job (not yet added to a session)."""
    return Job(
        kind=kind,
        params=params,
        priority=priority,
        max_attempts=max_attempts,
        after_job_id=after_job_id,
        run_id=run_id,
        status=Status.QUEUED,
        progress=0.0,
        message="",
        attempts=0,
        cancel_requested=False,
        error="",
        log_tail="",
        result={},
    )


def enqueue_many(session: Session, kind: str, params: Sequence[dict[str, Any]]) -> list[Job]:
    """`enqueue` of one kind for each of `params`, in one flush: the jobs' INSERT goes out
    in batches (one round trip per batch on a server database, not one per job)."""
    jobs = [enqueue_row(kind, p) for p in params]
    session.add_all(jobs)
    session.flush()
    session.add_all([job_event(job) for job in jobs])
    return jobs


def claim(db: Database, worker_id: str, kinds: Sequence[str] | None = None) -> Claimed | None:
    """Take the next runnable job, or None. One UPDATE ... RETURNING: atomic everywhere.

    On SQLite the write transaction holds the database lock from BEGIN, so two claimers
    serialise; on PostgreSQL the pick locks its row and skips rows locked by other claimers
    (`FOR UPDATE SKIP LOCKED`), and the `status = 'queued'` re-check in the UPDATE makes any
    other lost race return no row, after which we try the next candidate.
    """
    candidate = aliased(Job)
    parent = aliased(Job)
    dependency_done = exists(
        select(parent.id).where(
            parent.id == candidate.after_job_id, parent.status == Status.SUCCEEDED
        )
    )
    pick = select(candidate.id).where(
        candidate.status == Status.QUEUED,
        or_(candidate.after_job_id.is_(None), dependency_done),
    )
    if kinds is not None:
        pick = pick.where(candidate.kind.in_(list(kinds)))
    pick = pick.order_by(candidate.priority, candidate.id).limit(1)
    # PostgreSQL: the candidate's row is locked as it is picked, and rows other claimers
    # hold are skipped, so concurrent claimers take different jobs at once instead of all
    # queueing on the same row's lock and all but one finding it taken (SQLite renders no
    # FOR UPDATE: its write lock already serialises claimers).
    pick_free = pick.with_for_update(skip_locked=True, of=candidate)
    for _ in range(5):
        now = utcnow()
        with db.write() as s:
            row = s.execute(
                update(Job)
                .where(Job.id == pick_free.scalar_subquery(), Job.status == Status.QUEUED)
                .values(
                    status=Status.RUNNING,
                    worker_id=worker_id,
                    attempts=Job.attempts + 1,
                    heartbeat_at=now,
                    started_at=now,
                    updated_at=now,
                    cancel_requested=False,
                    error="",
                    log_tail="",
                )
                .returning(Job.id, Job.kind, Job.params, Job.attempts, Job.run_id)
            ).first()
            if row is None:
                # Nothing queued, or every queued job is being claimed by others right now
                # (PostgreSQL): look again only if something is still queued.
                still = s.scalar(pick)
                if still is None:
                    return None
                continue
            _emit_and_sync(s, row.id)
            return Claimed(
                id=row.id,
                kind=row.kind,
                params=row.params,
                attempts=row.attempts,
                run_id=row.run_id,
            )
    return None


def _owned(job_id: int, worker_id: str) -> Any:
    return (Job.id == job_id) & (Job.status == Status.RUNNING) & (Job.worker_id == worker_id)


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
    if status == Status.SUCCEEDED:
        # Final: not the last progress report of the work ("step 61696/60000").
        values["progress"] = 1.0
        values["message"] = "done"
    if result is not None:
        values["result"] = result
    if log_tail is not None:
        values["log_tail"] = log_tail[-LOG_TAIL_CHARS:]
    if not is_owned(session, job_id, worker_id):
        return False
    if log_tail is not None:
        session.execute(update(Job).where(Job.id == job_id).values(log_tail=values["log_tail"]))
    _end_attempt(session, job_id, status)
    session.execute(update(Job).where(_owned(job_id, worker_id)).values(**values))
    _emit_and_sync(session, job_id)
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
    with db.write() as s:
        if not is_owned(s, job_id, worker_id):
            return False
        _end_attempt(s, job_id, "released", None if log_tail is None else log_tail)
        values: dict[str, Any] = {
            "status": Status.QUEUED,
            "worker_id": None,
            "attempts": Job.attempts - 1,
            "message": reason,
        }
        if log_tail is not None:
            values["log_tail"] = log_tail[-LOG_TAIL_CHARS:]
        s.execute(update(Job).where(Job.id == job_id).values(**values))
        _emit_and_sync(s, job_id)
        return True


def _lost(session: Session, job: Job, reason: str) -> None:
    """A running job whose worker died: the attempt is used up (a job that kills its worker
    must not be retried forever); requeued while attempts remain, else failed."""
    _end_attempt(session, job.id, "lost")
    job.worker_id = None
    if job.attempts < job.max_attempts:
        job.status = Status.QUEUED
        job.message = f"{reason}; requeued"
    else:
        job.status = Status.FAILED
        job.error = f"{reason}; gave up after {job.attempts} attempts"
        job.finished_at = utcnow()
    session.flush()
    session.add(job_event(job))
    _sync_run_status(session, job.id)


def requeue_lost(db: Database, job_id: int, worker_id: str, reason: str) -> str:
    """The worker of `job_id` died (a Ray task, a killed process): requeue or fail it.

    Returns the job's new status, or "gone" if the worker no longer owned it.
    """
    with db.write() as s:
        job = s.scalar(select(Job).where(_owned(job_id, worker_id)))
        if job is None:
            return "gone"  # already finished (e.g. a hard cancel) or taken over
        _lost(s, job, reason)
        return job.status


def release_workers(
    db: Database, worker_ids: Sequence[str], reason: str, *, crashed: bool
) -> list[int]:
    """The running jobs of these workers, which have ended: ids of the jobs changed.

    `crashed`: the workers died (killed, out of memory) and each attempt counts, as in
    `requeue_lost`. Otherwise they were stopped on purpose (the pool's shutdown) and the
    jobs go back to the queue without using an attempt, as in `release`.
    """
    if not worker_ids:
        return []
    with db.write() as s:
        jobs = s.scalars(
            select(Job).where(Job.status == Status.RUNNING, Job.worker_id.in_(list(worker_ids)))
        ).all()
        for job in jobs:
            if crashed:
                _lost(s, job, reason)
                continue
            _end_attempt(s, job.id, "released")
            job.status, job.worker_id, job.message = Status.QUEUED, None, reason
            job.attempts = max(job.attempts - 1, 0)
            s.flush()
            s.add(job_event(job))
            _sync_run_status(s, job.id)
        return [j.id for j in jobs]


def request_cancel(session: Session, job_id: int) -> Job:
    """Queued: cancelled now. Running: flagged; its worker stops within a heartbeat."""
    job = session.get(Job, job_id)
    if job is None:
        raise LookupError(f"job {job_id} not found")
    if job.status in TERMINAL_STATUSES:
        raise JobStateError(f"job {job_id} is already {job.status}")
    if job.status == Status.QUEUED:
        job.status = Status.CANCELLED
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
    if job.status not in (Status.FAILED, Status.CANCELLED):
        raise JobStateError(
            f"only failed or cancelled jobs can be retried; job {job_id} is {job.status}"
        )
    job.status = Status.QUEUED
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
            select(Job).where(Job.status == Status.RUNNING, Job.heartbeat_at < cutoff)
        ).all()
        for job in stale:
            _lost(s, job, f"worker {job.worker_id} stopped heartbeating (attempt {job.attempts})")
            out["requeued" if job.status == Status.QUEUED else "failed"].append(job.id)
        parent = aliased(Job)
        orphans = s.scalars(
            select(Job)
            .join(parent, parent.id == Job.after_job_id)
            .where(
                Job.status == Status.QUEUED, parent.status.in_((Status.FAILED, Status.CANCELLED))
            )
        ).all()
        for job in orphans:
            job.status = Status.FAILED
            job.error = f"dependency job {job.after_job_id} did not succeed"
            job.finished_at = utcnow()
            out["failed"].append(job.id)
        s.flush()
        for job in orphans:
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
