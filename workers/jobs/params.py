"""Parameter models of the job kinds: what the API validates before it queues a job.

Importable without torch or the simulator (the API process loads this module); names of
tracks and layouts are checked against `workers.sim` only when it can be imported cheaply.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

DEFAULT_TRACK = "paper"
DEFAULT_LAYOUT = "paper17"


def _check_track(name: str) -> str:
    from workers.sim import TRACKS

    if name not in TRACKS:
        raise ValueError(f"unknown track {name!r}; choose one of {', '.join(sorted(TRACKS))}")
    return name


def _check_layout(name: str) -> str:
    from workers.sim import LAYOUTS

    if name not in LAYOUTS:
        raise ValueError(f"unknown layout {name!r}; choose one of {', '.join(sorted(LAYOUTS))}")
    return name


class JobParams(BaseModel):
    # Unknown fields are a mistake the user should hear about, not silently dropped.
    model_config = ConfigDict(extra="forbid")


class PlaceParams(JobParams):
    track: str = Field(DEFAULT_TRACK, max_length=64)
    layout: str = Field(DEFAULT_LAYOUT, max_length=64)
    layout_seed: int = Field(0, ge=0, le=2**31 - 1)

    @field_validator("track")
    @classmethod
    def _track(cls, v: str) -> str:
        return _check_track(v)

    @field_validator("layout")
    @classmethod
    def _layout(cls, v: str) -> str:
        return _check_layout(v)


class DemosParams(PlaceParams):
    """Synthetic demonstrations: several participant profiles, then expert selection."""

    participants: int = Field(4, ge=1, le=12)
    rounds: int = Field(8, ge=1, le=20, description="recorded rounds per participant")
    practice_rounds: int = Field(2, ge=0, le=5)
    seed: int = Field(0, ge=0, le=2**31 - 1)
    prefix: str = Field("synthetic", min_length=1, max_length=40, pattern=r"^[A-Za-z0-9_.-]+$")


class ImportParams(JobParams):
    """Import drives from a CSV file in the data folder's `imports/` (or an absolute path)."""

    path: str = Field(min_length=1, max_length=1000)


class GPFitParams(PlaceParams):
    """Fit D(s), V(s) to the drives of one driver (default: the expert of the place)."""

    driver: str | None = Field(None, max_length=128)
    source: Literal["person", "synthetic", "agent", "import"] | None = None
    name: str | None = Field(None, max_length=128)
    include_practice: bool = False


class TrainParams(JobParams):
    """Train the run `run_id`: its config and GP fit are on the run row."""

    run_id: int = Field(ge=1)


class EvaluateParams(JobParams):
    run_id: int = Field(ge=1)
    checkpoint_step: int | None = Field(None, ge=0, description="default: the latest")
    rounds: int = Field(7, ge=1, le=50)
    mode: Literal["deterministic", "stochastic"] = "deterministic"
    track: str | None = Field(None, max_length=64, description="default: the run's track")
    layout: str | None = Field(None, max_length=64, description="default: the run's layout")
    layout_seed: int | None = Field(None, ge=0, le=2**31 - 1)
    seed: int = Field(0, ge=0, le=2**31 - 1)

    @field_validator("track")
    @classmethod
    def _track(cls, v: str | None) -> str | None:
        return None if v is None else _check_track(v)

    @field_validator("layout")
    @classmethod
    def _layout(cls, v: str | None) -> str | None:
        return None if v is None else _check_layout(v)


class RunConfig(JobParams):
    """What a user sets when creating a run; the rest of `TrainConfig` keeps its defaults.

    `overrides` go to the learner's config as they are and are checked by the worker (the
    API never imports the learner); the named fields are checked here.
    """

    track: str = Field(DEFAULT_TRACK, max_length=64)
    layout: str = Field(DEFAULT_LAYOUT, max_length=64)
    layout_seed: int | None = Field(None, ge=0, le=2**31 - 1)
    total_steps: int = Field(20_000, ge=1, le=1_000_000_000)
    num_envs: int = Field(4, ge=1, le=256)
    reward_mode: Literal["deterministic", "stochastic"] = "stochastic"
    policy: Literal["mdn", "gaussian"] = "mdn"
    checkpoint_every_updates: int = Field(5, ge=1, le=100_000)
    overrides: dict[str, Any] = Field(default_factory=dict)

    @field_validator("track")
    @classmethod
    def _track(cls, v: str) -> str:
        return _check_track(v)

    @field_validator("layout")
    @classmethod
    def _layout(cls, v: str) -> str:
        return _check_layout(v)

    @model_validator(mode="after")
    def _no_shadowing(self) -> RunConfig:
        clash = set(self.overrides) & (set(type(self).model_fields) - {"overrides"})
        if clash:
            raise ValueError(f"set {sorted(clash)} as fields, not in overrides")
        return self


PARAMS: dict[str, type[JobParams]] = {
    "demos": DemosParams,
    "import": ImportParams,
    "gp-fit": GPFitParams,
    "train": TrainParams,
    "evaluate": EvaluateParams,
}
