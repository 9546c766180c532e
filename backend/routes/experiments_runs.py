from __future__ import annotations

from pathlib import Path as FsPath
from typing import Annotated, Literal

from fastapi import APIRouter, Query, Request
from fastapi.responses import FileResponse, Response
from sqlalchemy import func, select

from backend import metrics_read, runs_read
from backend.crud import create_experiment, create_job, create_run
from backend.deps import SessionDep, TxDep
from backend.errors import not_found
from backend.response_cache import VersionedCache
from backend.schemas import (
    MAX_ID,
    CheckpointOut,
    EvaluationIn,
    EvaluationOut,
    ExperimentIn,
    ExperimentOut,
    JobOut,
    Page,
    PathId,
    RunCreated,
    RunIn,
    RunMetrics,
    RunOut,
)
from db.models import Checkpoint, Evaluation, Experiment, Run

router = APIRouter(tags=["experiments"])

Limit = Annotated[int, Query(ge=1, le=1000)]
Offset = Annotated[int, Query(ge=0, le=MAX_ID)]
RunSort = Literal[
    "created_at", "-created_at", "name", "-name", "last_step", "-last_step", "id", "-id"
]


def _run(session: SessionDep, run_id: int) -> Run:
    run = session.get(Run, run_id)
    if run is None:
        raise not_found("run", run_id)
    return run


@router.get("/experiments", response_model=Page[ExperimentOut])
def list_experiments(
    session: SessionDep, limit: Limit = 100, offset: Offset = 0
) -> Page[ExperimentOut]:
    total = session.scalar(select(func.count(Experiment.id))) or 0
    rows = session.scalars(select(Experiment).order_by(Experiment.id).limit(limit).offset(offset))
    return Page(
        items=[ExperimentOut.model_validate(r) for r in rows],
        total=total,
        limit=limit,
        offset=offset,
    )


@router.post("/experiments", status_code=201, response_model=ExperimentOut)
def new_experiment(session: TxDep, body: ExperimentIn) -> ExperimentOut:
    return ExperimentOut.model_validate(create_experiment(session, body.name, body.description))


@router.get("/experiments/{experiment_id}", response_model=ExperimentOut)
def get_experiment(session: SessionDep, experiment_id: PathId) -> ExperimentOut:
    exp = session.get(Experiment, experiment_id)
    if exp is None:
        raise not_found("experiment", experiment_id)
    return ExperimentOut.model_validate(exp)


@router.post("/experiments/{experiment_id}/runs", status_code=201, response_model=RunCreated)
def new_run(session: TxDep, experiment_id: PathId, body: RunIn) -> RunCreated:
    """Create a run and queue its training, in one transaction."""
    run, job = create_run(session, experiment_id, body)
    return RunCreated(run=RunOut.model_validate(run), job=JobOut.model_validate(job))


@router.get("/runs", response_model=Page[RunOut])
async def list_runs(
    request: Request,
    experiment_id: Annotated[int | None, Query(ge=1, le=MAX_ID)] = None,
    status: Literal["queued", "running", "succeeded", "failed", "cancelled"] | None = None,
    name: Annotated[str | None, Query(max_length=128, description="substring")] = None,
    sort: RunSort = "-created_at",
    limit: Limit = 50,
    offset: Offset = 0,
) -> Response:
    """Runs, filtered, sorted and paginated.

    Sends an ETag; with `If-None-Match` an unchanged page answers 304 and no body.
    """
    rq = runs_read.RunQuery(experiment_id, status, name, sort, limit, offset)
    body, etag = await runs_read.read(request.app.state.db, _cache(request), rq)
    return _cached_answer(request, body, etag)


def _cache(request: Request) -> VersionedCache:
    return request.app.state.response_cache


def _cached_answer(request: Request, body: bytes, etag: str | None) -> Response:
    if etag is None:
        return Response(body, media_type="application/json")
    headers = {"ETag": etag, "Cache-Control": "no-cache"}
    if request.headers.get("if-none-match") == etag:
        return Response(status_code=304, headers=headers)
    return Response(body, media_type="application/json", headers=headers)


@router.get("/runs/{run_id}", response_model=RunOut)
def get_run(session: SessionDep, run_id: PathId) -> RunOut:
    return RunOut.model_validate(_run(session, run_id))


@router.get("/runs/{run_id}/metrics", response_model=RunMetrics)
async def run_metrics(
    request: Request,
    run_id: PathId,
    since_step: Annotated[int, Query(ge=-1, le=MAX_ID, description="steps after this one")] = -1,
    names: Annotated[str | None, Query(max_length=2000, description="comma-separated")] = None,
    limit: Annotated[int, Query(ge=1, le=1_000_000, description="points at most")] = 100_000,
) -> Response:
    """Metric points after `since_step`, one series per name, in step order (async: see
    `backend.metrics_read.read`).

    Sends an ETag; with `If-None-Match` an unchanged series answers 304 and no body.
    """
    wanted = tuple(sorted({n.strip() for n in (names or "").split(",") if n.strip()}))
    key = (run_id, since_step, wanted, limit)
    found = await metrics_read.read(request.app.state.db, _cache(request), key)
    if found is None:
        raise not_found("run", run_id)
    return _cached_answer(request, *found)


@router.get("/runs/{run_id}/checkpoints", response_model=list[CheckpointOut])
def run_checkpoints(session: SessionDep, run_id: PathId) -> list[CheckpointOut]:
    _run(session, run_id)
    rows = session.scalars(
        select(Checkpoint).where(Checkpoint.run_id == run_id).order_by(Checkpoint.step)
    )
    return [CheckpointOut.model_validate(r) for r in rows]


@router.get(
    "/checkpoints/{checkpoint_id}/download",
    response_class=FileResponse,
    responses={200: {"content": {"application/octet-stream": {}}}},
)
def download_checkpoint(
    request: Request, session: SessionDep, checkpoint_id: PathId
) -> FileResponse:
    ck = session.get(Checkpoint, checkpoint_id)
    if ck is None:
        raise not_found("checkpoint", checkpoint_id)
    root: FsPath = request.app.state.db.artifact_dir.resolve()
    path = (root / ck.path).resolve()
    # The row names a file inside the artifact folder, never anywhere else.
    if root not in path.parents or not path.is_file():
        raise not_found("checkpoint file", checkpoint_id)
    return FileResponse(
        path,
        media_type="application/octet-stream",
        filename=f"run{ck.run_id}-step{ck.step}{path.suffix}",
        headers={"X-Checksum-Sha256": ck.sha256},
    )


@router.post("/runs/{run_id}/evaluations", status_code=202, response_model=JobOut)
def queue_evaluation(session: TxDep, run_id: PathId, body: EvaluationIn) -> JobOut:
    if session.get(Run, run_id) is None:
        raise not_found("run", run_id)
    params = {"run_id": run_id, **body.model_dump(exclude_none=True)}
    return JobOut.model_validate(create_job(session, "evaluate", params, run_id=None))


@router.get("/evaluations", response_model=Page[EvaluationOut])
def list_evaluations(
    session: SessionDep,
    run_id: Annotated[int | None, Query(ge=1, le=MAX_ID)] = None,
    limit: Limit = 100,
    offset: Offset = 0,
) -> Page[EvaluationOut]:
    q = select(Evaluation)
    if run_id is not None:
        q = q.where(Evaluation.run_id == run_id)
    total = session.scalar(select(func.count()).select_from(q.subquery())) or 0
    rows = session.scalars(q.order_by(Evaluation.id).limit(limit).offset(offset)).all()
    return Page(
        items=[EvaluationOut.model_validate(r) for r in rows],
        total=total,
        limit=limit,
        offset=offset,
    )


@router.get("/evaluations/{evaluation_id}", response_model=EvaluationOut)
def get_evaluation(session: SessionDep, evaluation_id: PathId) -> EvaluationOut:
    ev = session.get(Evaluation, evaluation_id)
    if ev is None:
        raise not_found("evaluation", evaluation_id)
    return EvaluationOut.model_validate(ev)
