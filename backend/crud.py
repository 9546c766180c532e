"""Writes shared by routes and the first-start seeding; each runs in the caller's transaction.

HTTP-free: they raise the domain errors of `backend/exceptions.py` (which `backend/errors.py`
answers as 404, 409 and 422), so the seeding and tests call them outside any request.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, TypeVar

from pydantic import ValidationError
from sqlalchemy import delete, select
from sqlalchemy.orm import Session

from backend.exceptions import Conflict, Invalid, NotFound
from backend.schemas import ExperimentPatch, Labels, RunIn
from db import queue
from db.models import Drive, Evaluation, Experiment, GPFit, Job, Run, Status, utcnow
from workers.jobs.params import PARAMS

T = TypeVar("T")


def fetch(session: Session, model: type[T], key: Any, what: str, loc: list[str | int]) -> T:
    """The row of `model` with primary key `key`, or NotFound naming `what` at `loc`."""
    row = session.get(model, key)
    if row is None:
        raise NotFound(what, key, loc)
    return row


def validated_params(kind: str, params: dict[str, Any], loc: list[str | int]) -> dict[str, Any]:
    try:
        model = PARAMS[kind].model_validate(params)
    except ValidationError as exc:
        raise Invalid.from_validation(loc, exc) from None
    return model.model_dump(mode="json")


def create_job(
    session: Session,
    kind: str,
    params: dict[str, Any],
    *,
    priority: int = 0,
    max_attempts: int = queue.DEFAULT_MAX_ATTEMPTS,
    after_job_id: int | None = None,
    run_id: int | None = None,
    loc: list[str | int] | None = None,
) -> Job:
    """Queue a job; a GP fit's or an evaluation's row is made with it (status `queued`), so
    that its id can be answered at once. An evaluation's job carries its run's id."""
    loc = ["body", "params"] if loc is None else loc
    clean = validated_params(kind, params, loc)
    if after_job_id is not None and session.get(Job, after_job_id) is None:
        raise NotFound("job", after_job_id, ["body", "after_job_id"])
    if kind == "evaluate":
        run_id = int(clean["run_id"])
        if session.get(Run, run_id) is None:
            raise NotFound("run", run_id, [*loc, "run_id"])
    job = queue.enqueue(
        session,
        kind,
        clean,
        priority=priority,
        max_attempts=max_attempts,
        after_job_id=after_job_id,
        run_id=run_id,
    )
    if kind == "gp-fit":
        who = clean.get("driver") or "the expert"
        session.add(
            GPFit(
                name=clean.get("name") or f"{who} on {clean['track']}/{clean['layout']}",
                status=Status.QUEUED,
                source=clean.get("source") or "",
                drive_ids=[],
                summary={},
                job_id=job.id,
            )
        )
    elif kind == "evaluate":
        session.add(
            Evaluation(
                run_id=run_id,
                status=Status.QUEUED,
                mode=clean["mode"],
                rounds=clean["rounds"],
                collisions=0,
                completed=0,
                similarity={},
                job_id=job.id,
            )
        )
    session.flush()
    return job


def product_of(session: Session, job: Job) -> GPFit | Evaluation | None:
    """The row a gp-fit or evaluate job fills (made when it was queued)."""
    table = {"gp-fit": GPFit, "evaluate": Evaluation}.get(job.kind)
    if table is None:
        return None
    return session.scalar(select(table).where(table.job_id == job.id).order_by(table.id).limit(1))


def create_experiment(session: Session, name: str, description: str = "") -> Experiment:
    if session.scalar(select(Experiment.id).where(Experiment.name == name)) is not None:
        raise Conflict(f"an experiment named {name!r} exists", ["body", "name"])
    exp = Experiment(name=name, description=description, tags=[], note="")
    session.add(exp)
    session.flush()
    return exp


def create_run(
    session: Session, experiment_id: int, spec: RunIn, after_job_id: int | None = None
) -> tuple[Run, Job]:
    """A run and the training job that fills it: both, or neither."""
    if session.get(Experiment, experiment_id) is None:
        raise NotFound("experiment", experiment_id, ["path", "experiment_id"])
    if spec.gp_fit_id is not None:
        fit = fetch(session, GPFit, spec.gp_fit_id, "GP fit", ["body", "gp_fit_id"])
        if fit.status != Status.SUCCEEDED:
            raise Conflict(
                f"GP fit {fit.id} is {fit.status}, not fitted: wait for it or name another",
                ["body", "gp_fit_id"],
            )
    taken = session.scalar(
        select(Run.id).where(Run.experiment_id == experiment_id, Run.name == spec.name)
    )
    if taken is not None:
        raise Conflict(
            f"experiment {experiment_id} already has a run named {spec.name!r}", ["body", "name"]
        )
    run = Run(
        experiment_id=experiment_id,
        name=spec.name,
        config=spec.config.model_dump(mode="json"),
        seed=spec.seed,
        status=Status.QUEUED,
        gp_fit_id=spec.gp_fit_id,
        last_step=0,
        tags=[],
        note="",
    )
    session.add(run)
    session.flush()
    job = queue.enqueue(
        session, "train", {"run_id": run.id}, run_id=run.id, after_job_id=after_job_id
    )
    run.job_id = job.id
    session.flush()
    return run, job


def _label(row: Run | Experiment, patch: Labels) -> dict[str, Any]:
    """Apply the fields given; returns what changed (field -> new value, JSON-ready)."""
    changed: dict[str, Any] = {}
    if patch.tags is not None:
        tags = sorted(set(patch.tags))
        if tags != list(row.tags or []):
            row.tags = tags
            changed["tags"] = tags
    if patch.note is not None and patch.note != row.note:
        row.note = patch.note
        changed["note"] = patch.note
    if patch.archived is not None and patch.archived != (row.archived_at is not None):
        row.archived_at = utcnow() if patch.archived else None
        changed["archived_at"] = None if row.archived_at is None else row.archived_at.isoformat()
    return changed


def label_run(session: Session, run_id: int, patch: Labels) -> Run:
    run = fetch(session, Run, run_id, "run", ["path", "run_id"])
    changed = _label(run, patch)
    if changed:
        session.add(queue.run_event(run.id, changed))
    session.flush()
    return run


def label_experiment(session: Session, experiment_id: int, patch: ExperimentPatch) -> Experiment:
    exp = fetch(session, Experiment, experiment_id, "experiment", ["path", "experiment_id"])
    _label(exp, patch)
    if patch.description is not None:
        exp.description = patch.description
    session.flush()
    return exp


def fits_using(session: Session, drive_ids: set[int]) -> list[int]:
    """Ids of the GP fits made from any of these drives (a fit lists its drives)."""
    rows = session.execute(select(GPFit.id, GPFit.drive_ids)).all()
    return sorted(fid for fid, ids in rows if drive_ids & {int(i) for i in ids or []})


def delete_drive(session: Session, drive_id: int) -> None:
    drive = fetch(session, Drive, drive_id, "drive", ["path", "drive_id"])
    users = fits_using(session, {drive_id})
    if users:
        raise Conflict(
            f"drive {drive_id} is part of GP fit(s) {users}: delete those first",
            ["path", "drive_id"],
        )
    session.delete(drive)
    session.flush()


def _stop_jobs_of(session: Session, run: Run) -> None:
    """Queued jobs of the run are cancelled; a running one makes the deletion a conflict."""
    jobs = session.scalars(
        select(Job).where(Job.run_id == run.id, Job.status.in_((Status.QUEUED, Status.RUNNING)))
    ).all()
    running = [j.id for j in jobs if j.status == Status.RUNNING]
    if running:
        raise Conflict(
            f"run {run.id} has running job(s) {running}: cancel them first",
            ["path", "run_id"],
        )
    for job in jobs:
        queue.request_cancel(session, job.id)


def delete_run(session: Session, run_id: int, artifact_dir: Path) -> list[Path]:
    """The run, its metrics, checkpoints, evaluations and the agent's drives and GP fits
    from them; returns the folders to remove once this transaction has committed."""
    run = fetch(session, Run, run_id, "run", ["path", "run_id"])
    _stop_jobs_of(session, run)
    drive_ids = set(session.scalars(select(Drive.id).where(Drive.run_id == run_id)))
    agent_fits = {
        f
        for f in session.scalars(
            select(Evaluation.agent_gp_fit_id).where(Evaluation.run_id == run_id)
        )
        if f is not None
    }
    others = sorted(set(fits_using(session, drive_ids)) - agent_fits) if drive_ids else []
    if others:
        raise Conflict(
            f"drives of run {run_id} are part of GP fit(s) {others}: delete those first",
            ["path", "run_id"],
        )
    if agent_fits:
        session.execute(delete(GPFit).where(GPFit.id.in_(agent_fits)))
    if drive_ids:
        session.execute(delete(Drive).where(Drive.id.in_(drive_ids)))
    session.delete(run)
    session.flush()
    from workers.jobs.train import run_dir

    return [run_dir(artifact_dir, run_id)]


def delete_experiment(session: Session, experiment_id: int, artifact_dir: Path) -> list[Path]:
    exp = fetch(session, Experiment, experiment_id, "experiment", ["path", "experiment_id"])
    folders: list[Path] = []
    run_ids = session.scalars(select(Run.id).where(Run.experiment_id == experiment_id)).all()
    for run_id in run_ids:
        try:
            folders += delete_run(session, run_id, artifact_dir)
        except Conflict as exc:
            raise Conflict(exc.msg, ["path", "experiment_id"]) from None
    session.delete(exp)
    session.flush()
    return folders
