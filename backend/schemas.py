"""API schemas: what clients send and get. Tables are in `db/models.py`."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Generic, Literal, TypeVar

from fastapi import Path
from pydantic import BaseModel, ConfigDict, Field, create_model

from db.models import Status
from workers.jobs.params import (
    DemosParams,
    EvaluateParams,
    GPFitParams,
    ImportParams,
    RunConfig,
)

T = TypeVar("T")

# Ids and counters are bounded so that no query parameter overflows a 64-bit column.
MAX_ID = 2**62
PathId = Annotated[int, Path(ge=1, le=MAX_ID)]


class Out(BaseModel):
    model_config = ConfigDict(from_attributes=True)


class In(BaseModel):
    model_config = ConfigDict(extra="forbid")


class Page(BaseModel, Generic[T]):
    items: list[T]
    total: int
    limit: int
    offset: int


class ErrorItem(BaseModel):
    type: str = Field(description="what kind of error: not_found, conflict, value_error, ...")
    loc: list[str | int] = Field(
        description='where: ["body", field, ...], ["path", name], ["query", name] or []'
    )
    msg: str = Field(description="the problem in words")
    input: Any = Field(None, description="the value refused (422 only)")


class ErrorBody(BaseModel):
    """Every error answer: a list of problems, FastAPI's 422 shape."""

    detail: list[ErrorItem]


class Health(BaseModel):
    status: Literal["ok"]
    schema_revision: str | None
    version: str


# -- tracks -------------------------------------------------------------------------------


class TrackOut(BaseModel):
    name: str
    length_m: float


class LayoutOut(BaseModel):
    name: str


# -- drivers and drives -------------------------------------------------------------------


class DriverOut(Out):
    id: int
    name: str
    kind: str
    expert: bool
    profile: dict[str, Any]
    created_at: datetime


class DriveOut(BaseModel):
    id: int
    driver_id: int
    driver: str
    track: str
    layout: str
    layout_seed: int
    source: str
    round: int
    practice: bool
    n_samples: int
    duration_s: float
    distance_m: float
    run_id: int | None
    evaluation_id: int | None
    created_at: datetime


class DriveSamples(BaseModel):
    id: int
    columns: dict[str, list[float]]


# -- GP fits ------------------------------------------------------------------------------


class GPFitOut(Out):
    id: int
    name: str
    status: Status = Field(description="of its job; the fit's parts are there once succeeded")
    layout_id: int | None
    driver_id: int | None
    source: str
    drive_ids: list[Any]
    track_length_m: float | None
    summary: dict[str, Any]
    job_id: int | None
    created_at: datetime


class Band(BaseModel):
    mean: list[float]
    lower: list[float]
    upper: list[float]


class GPBands(BaseModel):
    id: int
    s_m: list[float]
    z: float = Field(description="half-width of the band in standard deviations (99 %: 2.576)")
    D: Band
    V: Band


class GPSamples(BaseModel):
    id: int
    s_m: list[float]
    D: list[list[float]]
    V: list[list[float]]


# -- experiments and runs -----------------------------------------------------------------


class ExperimentIn(In):
    name: str = Field(min_length=1, max_length=128)
    description: str = Field("", max_length=10_000)


Tag = Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.:/+-]+$")]
Tags = Annotated[list[Tag], Field(max_length=32)]
Note = Annotated[str, Field(max_length=10_000)]


class Labels(In):
    """A change of a run's or an experiment's labels: each field given is set."""

    tags: Tags | None = Field(None, description="the whole set (replaces the old one)")
    note: Note | None = None
    archived: bool | None = Field(None, description="archived ones are left out of lists")


class ExperimentPatch(Labels):
    description: str | None = Field(None, max_length=10_000)


class ExperimentOut(Out):
    id: int
    name: str
    description: str
    tags: list[str]
    note: str
    archived_at: datetime | None
    created_at: datetime


class RunIn(In):
    name: str = Field(min_length=1, max_length=128)
    seed: int = Field(1, ge=0, le=2**31 - 1)
    gp_fit_id: int | None = Field(None, ge=1, le=MAX_ID, description="default: the latest")
    config: RunConfig = Field(default_factory=RunConfig)


class RunOut(Out):
    id: int
    experiment_id: int
    name: str
    config: dict[str, Any]
    seed: int
    status: Status
    gp_fit_id: int | None
    job_id: int | None
    last_step: int
    tags: list[str]
    note: str
    archived_at: datetime | None
    created_at: datetime
    updated_at: datetime


class MetricSeries(BaseModel):
    step: list[int]
    value: list[float]


class RunMetrics(BaseModel):
    run_id: int
    since_step: int
    last_step: int | None = Field(description="the newest step returned (ask since it next)")
    series: dict[str, MetricSeries]


class CheckpointOut(Out):
    id: int
    run_id: int
    step: int
    size_bytes: int
    sha256: str
    created_at: datetime


# The evaluation job's parameters but the run, which the URL names: one owner of the
# fields, their bounds and defaults (workers.jobs.params); the job's own checks run when
# the route queues it (crud.create_job), so a bad track is a 422 naming the field.
EvaluationIn = create_model(
    "EvaluationIn",
    __base__=In,
    **{
        name: (info.annotation, info)
        for name, info in EvaluateParams.model_fields.items()
        if name != "run_id"
    },
)


class EvaluationOut(Out):
    id: int
    run_id: int
    status: Status = Field(description="of its job; the numbers are there once succeeded")
    checkpoint_id: int | None
    layout_id: int | None
    mode: str
    rounds: int
    collisions: int
    completed: int
    human_gp_fit_id: int | None
    agent_gp_fit_id: int | None
    similarity: dict[str, Any]
    job_id: int | None
    created_at: datetime


# -- jobs ---------------------------------------------------------------------------------


class _JobIn(In):
    priority: int = Field(0, ge=-1000, le=1000, description="lower runs first")
    max_attempts: int = Field(3, ge=1, le=20)
    after_job_id: int | None = Field(None, ge=1, le=MAX_ID, description="wait for this job")


class DemosJobIn(_JobIn):
    kind: Literal["demos"]
    params: DemosParams = Field(default_factory=DemosParams)


class ImportJobIn(_JobIn):
    kind: Literal["import"]
    params: ImportParams


class GPFitJobIn(_JobIn):
    kind: Literal["gp-fit"]
    params: GPFitParams = Field(default_factory=GPFitParams)


class EvaluateJobIn(_JobIn):
    kind: Literal["evaluate"]
    params: EvaluateParams


# Each kind's parameters are their own schema; trainings are queued by creating a run.
JobIn = Annotated[
    DemosJobIn | ImportJobIn | GPFitJobIn | EvaluateJobIn, Field(discriminator="kind")
]


class JobOut(Out):
    id: int
    kind: str
    params: dict[str, Any]
    status: Status
    priority: int
    progress: float
    message: str
    attempts: int
    max_attempts: int
    worker_id: str | None
    heartbeat_at: datetime | None
    cancel_requested: bool
    error: str
    result: dict[str, Any]
    after_job_id: int | None
    run_id: int | None
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None


class AttemptLog(Out):
    attempt: int = Field(description="1 for its first run, and so on (clean stops included)")
    worker_id: str | None
    outcome: str = Field(description="succeeded, failed, cancelled, released or lost")
    text: str
    ended_at: datetime


class JobLogs(BaseModel):
    id: int
    status: Status
    log_tail: str = Field(description="the log of the newest attempt (the running one's)")
    error: str
    attempts: list[AttemptLog] = Field(description="every ended attempt, oldest first")


class RunCreated(BaseModel):
    run: RunOut
    job: JobOut


class ImportResult(BaseModel):
    drives: list[DriveOut]
    sha256: str = Field(description="of the file: the same file uploaded again is stored once")
    duplicate: bool = Field(description="true: stored before; these are the drives from then")
