from __future__ import annotations

import shutil
from pathlib import Path as FsPath
from typing import Annotated, Literal

from fastapi import APIRouter, Query, Request
from fastapi.responses import FileResponse, Response
from sqlalchemy import select

from backend import crud, metrics_read, runs_read
from backend.crud import fetch
from backend.deps import SessionDep, TxDep
from backend.errors import not_found, responses
from backend.pagination import Limit, Offset, page
from backend.response_cache import VersionedCache, etag_matches
from backend.schemas import (
    MAX_ID,
    CheckpointOut,
    EvaluationIn,
    EvaluationOut,
    ExperimentIn,
    ExperimentOut,
    ExperimentPatch,
    JobOut,
    Labels,
    Page,
    PathId,
    RunCreated,
    RunIn,
    RunMetrics,
    RunOut,
    Tag,
)
from db.models import Checkpoint, Evaluation, Experiment, Run, Status

router = APIRouter(tags=["experiments"])

Archived = Literal["exclude", "only", "include"]
NOT_MODIFIED = {304: {"description": "unchanged since the ETag sent in If-None-Match"}}


def _run(session: SessionDep, run_id: int) -> Run:
    return fetch(session, Run, run_id, "run", ["path", "run_id"])


def _experiment(session: SessionDep, experiment_id: int) -> Experiment:
    return fetch(session, Experiment, experiment_id, "experiment", ["path", "experiment_id"])


def _remove(folders: list[FsPath]) -> None:
    # After the commit: a folder is never gone while its rows are still there.
    for folder in folders:
        shutil.rmtree(folder, ignore_errors=True)


# -- experiments ---------------------------------------------------------------------------


@router.get("/experiments", response_model=Page[ExperimentOut])
def list_experiments(
    session: SessionDep,
    tag: Annotated[list[Tag] | None, Query(description="has every one of these tags")] = None,
    archived: Archived = "exclude",
    limit: Limit = 100,
    offset: Offset = 0,
) -> Page[ExperimentOut]:
    q = select(Experiment)
    if archived == "exclude":
        q = q.where(Experiment.archived_at.is_(None))
    elif archived == "only":
        q = q.where(Experiment.archived_at.is_not(None))
    wanted = set(tag or [])
    if wanted:
        # Experiments are few: their tags are filtered here, portable to every store.
        ids = [e.id for e in session.scalars(q) if wanted <= set(e.tags or [])]
        q = q.where(Experiment.id.in_(ids))
    return page(session, q.order_by(Experiment.id), ExperimentOut.model_validate, limit, offset)


@router.post(
    "/experiments",
    status_code=201,
    response_model=ExperimentOut,
    responses=responses(409),
)
def new_experiment(session: TxDep, body: ExperimentIn) -> ExperimentOut:
    return ExperimentOut.model_validate(
        crud.create_experiment(session, body.name, body.description)
    )


@router.get("/experiments/{experiment_id}", response_model=ExperimentOut)
def get_experiment(session: SessionDep, experiment_id: PathId) -> ExperimentOut:
    return ExperimentOut.model_validate(_experiment(session, experiment_id))


@router.patch("/experiments/{experiment_id}", response_model=ExperimentOut)
def label_experiment(session: TxDep, experiment_id: PathId, body: ExperimentPatch) -> ExperimentOut:
    """Set tags, the note, the description, or archive (`archived: true`) and restore."""
    return ExperimentOut.model_validate(crud.label_experiment(session, experiment_id, body))


@router.delete("/experiments/{experiment_id}", status_code=204, responses=responses(409))
def delete_experiment(request: Request, experiment_id: PathId) -> Response:
    """The experiment and all its runs, with their artifacts (409 while a job of one runs)."""
    db = request.app.state.db
    with db.write() as s:
        folders = crud.delete_experiment(s, experiment_id, db.artifact_dir)
    _remove(folders)
    return Response(status_code=204)


@router.get(
    "/experiments/{experiment_id}/runs", response_model=Page[RunOut], responses=NOT_MODIFIED
)
async def list_experiment_runs(
    request: Request,
    experiment_id: PathId,
    status: Status | None = None,
    tag: Annotated[list[Tag] | None, Query(description="has every one of these tags")] = None,
    config: Annotated[
        list[str] | None, Query(max_length=200, description="key=value, e.g. total_steps=500")
    ] = None,
    archived: Archived = "exclude",
    sort: Annotated[str, Query(pattern=runs_read.SORT_PATTERN)] = "-created_at",
    limit: Limit = 50,
    offset: Offset = 0,
) -> Response:
    """The runs of one experiment: `GET /api/runs?experiment_id=` with a 404 for a missing one."""
    with request.app.state.db.read() as s:
        _experiment(s, experiment_id)
    rq = runs_read.RunQuery(
        experiment_id,
        status,
        None,
        sort,
        limit,
        offset,
        tuple(sorted(set(tag or []))),
        runs_read.parse_config_filters(config),
        archived,
    )
    body, etag = await runs_read.read(request.app.state.db, _cache(request), rq)
    return _cached_answer(request, body, etag)


@router.post(
    "/experiments/{experiment_id}/runs",
    status_code=201,
    response_model=RunCreated,
    responses=responses(409),
)
def new_run(session: TxDep, experiment_id: PathId, body: RunIn) -> RunCreated:
    """Create a run and queue its training, in one transaction."""
    run, job = crud.create_run(session, experiment_id, body)
    return RunCreated(run=RunOut.model_validate(run), job=JobOut.model_validate(job))


# -- runs ----------------------------------------------------------------------------------


@router.get("/runs", response_model=Page[RunOut], responses=NOT_MODIFIED)
async def list_runs(
    request: Request,
    experiment_id: Annotated[int | None, Query(ge=1, le=MAX_ID)] = None,
    status: Status | None = None,
    name: Annotated[str | None, Query(max_length=128, description="substring")] = None,
    tag: Annotated[list[Tag] | None, Query(description="has every one of these tags")] = None,
    config: Annotated[
        list[str] | None,
        Query(max_length=200, description="key=value (dotted keys), e.g. total_steps=500"),
    ] = None,
    archived: Archived = "exclude",
    sort: Annotated[
        str,
        Query(
            pattern=runs_read.SORT_PATTERN,
            description="a column, or metric:<name> (its final value); '-' for descending",
        ),
    ] = "-created_at",
    limit: Limit = 50,
    offset: Offset = 0,
) -> Response:
    """Runs, filtered, sorted and paginated.

    Sends an ETag; with `If-None-Match` an unchanged page answers 304 and no body (not when
    sorted by a metric, whose values the run list's revision does not follow).
    """
    rq = runs_read.RunQuery(
        experiment_id,
        status,
        name,
        sort,
        limit,
        offset,
        tuple(sorted(set(tag or []))),
        runs_read.parse_config_filters(config),
        archived,
    )
    body, etag = await runs_read.read(request.app.state.db, _cache(request), rq)
    return _cached_answer(request, body, etag)


def _cache(request: Request) -> VersionedCache:
    return request.app.state.response_cache


def _cached_answer(request: Request, body: bytes, etag: str | None) -> Response:
    if etag is None:
        return Response(body, media_type="application/json")
    headers = {"ETag": etag, "Cache-Control": "no-cache"}
    if etag_matches(request.headers.get("if-none-match"), etag):
        return Response(status_code=304, headers=headers)
    return Response(body, media_type="application/json", headers=headers)


@router.get("/runs/{run_id}", response_model=RunOut)
def get_run(session: SessionDep, run_id: PathId) -> RunOut:
    return RunOut.model_validate(_run(session, run_id))


@router.patch("/runs/{run_id}", response_model=RunOut)
def label_run(session: TxDep, run_id: PathId, body: Labels) -> RunOut:
    """Set tags or the note, or archive (`archived: true`) and restore."""
    return RunOut.model_validate(crud.label_run(session, run_id, body))


@router.delete("/runs/{run_id}", status_code=204, responses=responses(409))
def delete_run(request: Request, run_id: PathId) -> Response:
    """The run with its metrics, checkpoints (files too), evaluations and agent drives.

    Its queued jobs are cancelled; while one of them runs, the answer is 409.
    """
    db = request.app.state.db
    with db.write() as s:
        folders = crud.delete_run(s, run_id, db.artifact_dir)
    _remove(folders)
    return Response(status_code=204)


@router.get("/runs/{run_id}/metrics", response_model=RunMetrics, responses=NOT_MODIFIED)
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
        raise not_found("run", run_id, ["path", "run_id"])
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
    ck = fetch(session, Checkpoint, checkpoint_id, "checkpoint", ["path", "checkpoint_id"])
    root: FsPath = request.app.state.db.artifact_dir.resolve()
    path = (root / ck.path).resolve()
    # The row names a file inside the artifact folder, never anywhere else.
    if root not in path.parents or not path.is_file():
        raise not_found("checkpoint file", checkpoint_id, ["path", "checkpoint_id"])
    return FileResponse(
        path,
        media_type="application/octet-stream",
        filename=f"run{ck.run_id}-step{ck.step}{path.suffix}",
        headers={"X-Checksum-Sha256": ck.sha256},
    )


# -- evaluations ---------------------------------------------------------------------------


@router.post(
    "/runs/{run_id}/evaluations",
    status_code=202,
    response_model=EvaluationOut,
    responses={202: {"headers": {"Location": {"schema": {"type": "string"}}}}},
)
def queue_evaluation(
    session: TxDep, response: Response, run_id: PathId, body: EvaluationIn
) -> EvaluationOut:
    """Queue an evaluation: the answer is the evaluation itself (status `queued`, its
    `job_id`), at `Location` until its job ends and after."""
    _run(session, run_id)
    params = {"run_id": run_id, **body.model_dump(exclude_none=True)}
    job = crud.create_job(session, "evaluate", params, loc=["body"])
    ev = crud.product_of(session, job)
    assert ev is not None
    response.headers["Location"] = f"/api/evaluations/{ev.id}"
    return EvaluationOut.model_validate(ev)


@router.get("/runs/{run_id}/evaluations", response_model=Page[EvaluationOut])
def run_evaluations(
    session: SessionDep, run_id: PathId, limit: Limit = 100, offset: Offset = 0
) -> Page[EvaluationOut]:
    _run(session, run_id)
    q = select(Evaluation).where(Evaluation.run_id == run_id).order_by(Evaluation.id)
    return page(session, q, EvaluationOut.model_validate, limit, offset)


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
    return page(session, q.order_by(Evaluation.id), EvaluationOut.model_validate, limit, offset)


@router.get("/evaluations/{evaluation_id}", response_model=EvaluationOut)
def get_evaluation(session: SessionDep, evaluation_id: PathId) -> EvaluationOut:
    ev = fetch(session, Evaluation, evaluation_id, "evaluation", ["path", "evaluation_id"])
    return EvaluationOut.model_validate(ev)
