from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query
from sqlalchemy import select

from backend.crud import create_job, fetch
from backend.deps import SessionDep, TxDep
from backend.errors import responses
from backend.pagination import Limit, Offset, page
from backend.schemas import MAX_ID, AttemptLog, JobIn, JobLogs, JobOut, Page, PathId
from db import queue
from db.models import Job, JobLog, Status

router = APIRouter(tags=["jobs"])


def _job(session: SessionDep, job_id: int) -> Job:
    return fetch(session, Job, job_id, "job", ["path", "job_id"])


@router.get("/jobs", response_model=Page[JobOut])
def list_jobs(
    session: SessionDep,
    status: Status | None = None,
    kind: Annotated[str | None, Query(max_length=32)] = None,
    run_id: Annotated[
        int | None, Query(ge=1, le=MAX_ID, description="its training and evaluations")
    ] = None,
    limit: Limit = 100,
    offset: Offset = 0,
) -> Page[JobOut]:
    q = select(Job)
    if status is not None:
        q = q.where(Job.status == status)
    if kind is not None:
        q = q.where(Job.kind == kind)
    if run_id is not None:
        q = q.where(Job.run_id == run_id)
    return page(session, q.order_by(Job.id.desc()), JobOut.model_validate, limit, offset)


@router.post("/jobs", status_code=201, response_model=JobOut, responses=responses(404))
def new_job(session: TxDep, body: JobIn) -> JobOut:
    """Queue a job of one kind with that kind's parameters (a GP fit or an evaluation
    queued here is made at once too, status `queued`)."""
    job = create_job(
        session,
        body.kind,
        body.params.model_dump(mode="json"),
        priority=body.priority,
        max_attempts=body.max_attempts,
        after_job_id=body.after_job_id,
        loc=["body", body.kind, "params"],
    )
    return JobOut.model_validate(job)


@router.get("/jobs/{job_id}", response_model=JobOut)
def get_job(session: SessionDep, job_id: PathId) -> JobOut:
    return JobOut.model_validate(_job(session, job_id))


@router.get("/jobs/{job_id}/logs", response_model=JobLogs)
def job_logs(session: SessionDep, job_id: PathId) -> JobLogs:
    """The log of every attempt (a retried or requeued job keeps the earlier ones)."""
    job = _job(session, job_id)
    attempts = session.scalars(
        select(JobLog).where(JobLog.job_id == job_id).order_by(JobLog.attempt)
    ).all()
    return JobLogs(
        id=job.id,
        status=job.status,
        log_tail=job.log_tail,
        error=job.error,
        attempts=[AttemptLog.model_validate(a) for a in attempts],
    )


@router.post("/jobs/{job_id}/cancel", response_model=JobOut, responses=responses(409))
def cancel_job(session: TxDep, job_id: PathId) -> JobOut:
    """Queued: cancelled at once. Running: its worker stops it within seconds. Done: 409."""
    return JobOut.model_validate(queue.request_cancel(session, job_id))


@router.post("/jobs/{job_id}/retry", response_model=JobOut, responses=responses(409))
def retry_job(session: TxDep, job_id: PathId) -> JobOut:
    """Queue a failed or cancelled job again (409 otherwise)."""
    return JobOut.model_validate(queue.retry(session, job_id))
