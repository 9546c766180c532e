from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Query
from sqlalchemy import func, select

from backend.crud import create_job
from backend.deps import SessionDep, TxDep
from backend.errors import not_found
from backend.schemas import MAX_ID, JobIn, JobLogs, JobOut, Page, PathId
from db import queue
from db.models import Job

router = APIRouter(tags=["jobs"])


def _job(session: SessionDep, job_id: int) -> Job:
    job = session.get(Job, job_id)
    if job is None:
        raise not_found("job", job_id)
    return job


@router.get("/jobs", response_model=Page[JobOut])
def list_jobs(
    session: SessionDep,
    status: Literal["queued", "running", "succeeded", "failed", "cancelled"] | None = None,
    kind: Annotated[str | None, Query(max_length=32)] = None,
    run_id: Annotated[int | None, Query(ge=1, le=MAX_ID)] = None,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
    offset: Annotated[int, Query(ge=0, le=MAX_ID)] = 0,
) -> Page[JobOut]:
    q = select(Job)
    if status is not None:
        q = q.where(Job.status == status)
    if kind is not None:
        q = q.where(Job.kind == kind)
    if run_id is not None:
        q = q.where(Job.run_id == run_id)
    total = session.scalar(select(func.count()).select_from(q.subquery())) or 0
    rows = session.scalars(q.order_by(Job.id.desc()).limit(limit).offset(offset)).all()
    return Page(
        items=[JobOut.model_validate(r) for r in rows], total=total, limit=limit, offset=offset
    )


@router.post("/jobs", status_code=201, response_model=JobOut)
def new_job(session: TxDep, body: JobIn) -> JobOut:
    job = create_job(
        session,
        body.kind,
        body.params,
        priority=body.priority,
        max_attempts=body.max_attempts,
        after_job_id=body.after_job_id,
    )
    return JobOut.model_validate(job)


@router.get("/jobs/{job_id}", response_model=JobOut)
def get_job(session: SessionDep, job_id: PathId) -> JobOut:
    return JobOut.model_validate(_job(session, job_id))


@router.get("/jobs/{job_id}/logs", response_model=JobLogs)
def job_logs(session: SessionDep, job_id: PathId) -> JobLogs:
    job = _job(session, job_id)
    return JobLogs(id=job.id, status=job.status, log_tail=job.log_tail, error=job.error)


@router.post("/jobs/{job_id}/cancel", response_model=JobOut)
def cancel_job(session: TxDep, job_id: PathId) -> JobOut:
    """Queued: cancelled at once. Running: its worker stops it within seconds. Done: 409."""
    return JobOut.model_validate(queue.request_cancel(session, job_id))


@router.post("/jobs/{job_id}/retry", response_model=JobOut)
def retry_job(session: TxDep, job_id: PathId) -> JobOut:
    """Queue a failed or cancelled job again (409 otherwise)."""
    return JobOut.model_validate(queue.retry(session, job_id))
