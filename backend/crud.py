"""Writes shared by routes and the first-start seeding; each runs in the caller's transaction."""

from __future__ import annotations

from typing import Any

from pydantic import ValidationError
from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.errors import conflict, not_found, validation_error
from backend.schemas import RunIn
from db import queue
from db.models import Experiment, GPFit, Job, Run
from workers.jobs.params import PARAMS


def validated_params(kind: str, params: dict[str, Any], loc: list[str | int]) -> dict[str, Any]:
    try:
        model = PARAMS[kind].model_validate(params)
    except ValidationError as exc:
        raise validation_error(loc, exc) from None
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
) -> Job:
    clean = validated_params(kind, params, ["body", "params"])
    if after_job_id is not None and session.get(Job, after_job_id) is None:
        raise not_found("job", after_job_id)
    return queue.enqueue(
        session,
        kind,
        clean,
        priority=priority,
        max_attempts=max_attempts,
        after_job_id=after_job_id,
        run_id=run_id,
    )


def create_experiment(session: Session, name: str, description: str = "") -> Experiment:
    if session.scalar(select(Experiment.id).where(Experiment.name == name)) is not None:
        raise conflict(f"an experiment named {name!r} exists")
    exp = Experiment(name=name, description=description)
    session.add(exp)
    session.flush()
    return exp


def create_run(
    session: Session, experiment_id: int, spec: RunIn, after_job_id: int | None = None
) -> tuple[Run, Job]:
    """A run and the training job that fills it: both, or neither."""
    if session.get(Experiment, experiment_id) is None:
        raise not_found("experiment", experiment_id)
    if spec.gp_fit_id is not None and session.get(GPFit, spec.gp_fit_id) is None:
        raise not_found("GP fit", spec.gp_fit_id)
    taken = session.scalar(
        select(Run.id).where(Run.experiment_id == experiment_id, Run.name == spec.name)
    )
    if taken is not None:
        raise conflict(f"experiment {experiment_id} already has a run named {spec.name!r}")
    run = Run(
        experiment_id=experiment_id,
        name=spec.name,
        config=spec.config.model_dump(mode="json"),
        seed=spec.seed,
        status="queued",
        gp_fit_id=spec.gp_fit_id,
        last_step=0,
    )
    session.add(run)
    session.flush()
    job = queue.enqueue(
        session, "train", {"run_id": run.id}, run_id=run.id, after_job_id=after_job_id
    )
    run.job_id = job.id
    session.flush()
    return run, job
