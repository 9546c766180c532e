"""Parameter models of the job kinds: what the API validates before it queues a job.

Importable without torch (the API process loads this module). Names of tracks and layouts
are checked against the registries of `workers.sim`, imported at the first check.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator

from workers.human.drive import DriveSource
from workers.human.profiles import (
    DEFAULT_PROFILES,
    SESSION_PARTICIPANTS,
    SESSION_PRACTICE_ROUNDS,
    SESSION_ROUNDS,
)
from workers.pipeline.evaluation import EVAL_ROUNDS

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

    # Bounded by the real profiles: more would be accepted here and fail in the worker.
    participants: int = Field(SESSION_PARTICIPANTS, ge=1, le=len(DEFAULT_PROFILES))
    rounds: int = Field(SESSION_ROUNDS, ge=1, le=20, description="recorded rounds per participant")
    practice_rounds: int = Field(SESSION_PRACTICE_ROUNDS, ge=0, le=5)
    seed: int = Field(0, ge=0, le=2**31 - 1)
    prefix: str = Field("synthetic", min_length=1, max_length=40, pattern=r"^[A-Za-z0-9_.-]+$")
    lookahead_m: float | None = Field(
        None,
        allow_inf_nan=False,
        description="how far ahead (m) the participants know the road and its barricades "
        "(workers.human.plan; at least MIN_LOOKAHEAD_M, 20 m); null: the whole layout",
    )

    @field_validator("lookahead_m")
    @classmethod
    def _lookahead(cls, v: float | None) -> float | None:
        # The bound lives with the planner (imported here lazily: it loads numba).
        from workers.human.plan import MIN_LOOKAHEAD_M

        if v is not None and v < MIN_LOOKAHEAD_M:
            raise ValueError(
                f"lookahead_m must be at least {MIN_LOOKAHEAD_M:.0f} m (a shorter sight "
                f"leaves no room to change lanes), or null for the whole layout; got {v}"
            )
        return v


class ImportParams(JobParams):
    """Import drives from a CSV file in the data folder's `imports/`, named relative to it.

    Nothing outside that folder: an absolute path or a `..` is refused (a job must not read
    the server's files), and so is a link that leads out (`import_csv.resolve`).
    """

    path: str = Field(min_length=1, max_length=1000, description="relative to imports/")

    @field_validator("path")
    @classmethod
    def _inside_imports(cls, v: str) -> str:
        import pathlib

        parts = v.replace("\\", "/").split("/")
        if (
            pathlib.PurePosixPath(v).is_absolute()
            or v.startswith(("~", "\\"))
            or ".." in parts
            or "\x00" in v
        ):
            raise ValueError("name a file inside the imports folder: no absolute path, no '..'")
        return v


class GPFitParams(PlaceParams):
    """Fit D(s), V(s) to the drives of one driver (default: the expert of the place)."""

    driver: str | None = Field(None, max_length=128)
    source: DriveSource | None = None
    name: str | None = Field(None, max_length=128)
    include_practice: bool = False
    people_only: bool = Field(
        False,
        description="person drives only: without a driver, the steadiest person of the place "
        "becomes its expert (the demos job's selection, among people) and is fitted",
    )


class TrainParams(JobParams):
    """Train the run `run_id`: its config and GP fit are on the run row."""

    run_id: int = Field(ge=1)


class EvaluateParams(JobParams):
    run_id: int = Field(ge=1)
    checkpoint_step: int | None = Field(None, ge=0, description="default: the latest")
    rounds: int = Field(EVAL_ROUNDS, ge=1, le=50)
    mode: Literal["deterministic", "stochastic"] = "deterministic"
    track: str | None = Field(
        None, max_length=64,
        description="default: the run's track; any track: on another road than the run's "
        "the band is the synthetic expert's of that road (driven once, minutes)",
    )  # fmt: skip
    layout: str | None = Field(None, max_length=64, description="default: the run's layout")
    layout_seed: int | None = Field(None, ge=0, le=2**31 - 1)
    seed: int = Field(0, ge=0, le=2**31 - 1)
    random_starts: bool = Field(
        False,
        description="every attempt starts at a random station of the right lane at the "
        "expert's mean speed there (seeded by seed)",
    )
    human_band: bool = Field(
        True,
        description="on another road than the run's, drive that road's synthetic expert for "
        "the human band (minutes once per road, then cached); false: collisions and "
        "barricades only, the band measures empty",
    )
    scorecard: bool = Field(
        False,
        description="also drive the other mode and rank both among the reference drivers "
        "(synthetic); minutes the first time per road, then cached",
    )
    std_scale: float = Field(
        1.0,
        gt=0,
        le=100,
        description="stochastic driving (and the scorecard's): sample with the policy's "
        "standard deviations times this (1: as learned)",
    )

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

    `overrides` set any other `TrainConfig` field (`{"learning_rate": 1e-4}`, `{"reward":
    {"weights": {...}}}`). They are checked here, against the learner's own config class
    and its checks, so that a bad one is refused when the run is created (HTTP 422), not
    when the training starts: `workers.rl.config` is plain data, importable without torch.
    Stored as checked, in JSON form (`"3e-4"` becomes `0.0003`).
    """

    track: str = Field(DEFAULT_TRACK, max_length=64)
    layout: str = Field(DEFAULT_LAYOUT, max_length=64)
    layout_seed: int | None = Field(None, ge=0, le=2**31 - 1)
    total_steps: int = Field(20_000, ge=1, le=1_000_000_000)
    num_envs: int = Field(4, ge=1, le=256)
    reward_mode: Literal["deterministic", "stochastic"] = "stochastic"
    policy: Literal["mdn", "gaussian"] = "mdn"
    checkpoint_every_updates: int = Field(5, ge=1, le=100_000)
    keep_checkpoints: int = Field(
        3, ge=1, le=10_000, description="newest checkpoints kept (and the best evaluated one)"
    )
    overrides: dict[str, Any] = Field(default_factory=dict)

    @field_validator("track")
    @classmethod
    def _track(cls, v: str) -> str:
        return _check_track(v)

    @field_validator("layout")
    @classmethod
    def _layout(cls, v: str) -> str:
        return _check_layout(v)

    @field_validator("overrides")
    @classmethod
    def _overrides(cls, v: dict[str, Any], info: ValidationInfo) -> dict[str, Any]:
        clash = set(v) & (set(cls.model_fields) - {"overrides"})
        if clash:
            raise ValueError(f"set {sorted(clash)} as fields, not in overrides")
        if not v or len(info.data) < len(cls.model_fields) - 1:
            return v  # nothing to check, or another field is already wrong (reported)
        return checked_overrides(learner_options(info.data, v, seed=1), v)

    def learner_options(self, seed: int) -> dict[str, Any]:
        """The keyword arguments of the learner's `TrainConfig` for this run."""
        return learner_options(self.model_dump(exclude={"overrides"}), self.overrides, seed)


def learner_options(fields: dict[str, Any], overrides: dict[str, Any], seed: int) -> dict[str, Any]:
    data: dict[str, Any] = {
        "track": fields["track"],
        "layout": fields["layout"],
        "layout_seed": fields["layout_seed"],
        "total_steps": fields["total_steps"],
        "num_envs": fields["num_envs"],
        "policy": fields["policy"],
        "checkpoint_every_updates": fields["checkpoint_every_updates"],
        "seed": seed,
        **overrides,
    }
    reward = data.pop("reward", {})
    reward = dict(reward) if isinstance(reward, dict) else reward
    if isinstance(reward, dict):
        reward.setdefault("mode", fields["reward_mode"])
    data["reward"] = reward
    return data


@functools.cache
def _train_config_adapter() -> Any:
    """Built once: making a TypeAdapter walks the whole config class."""
    from pydantic import TypeAdapter

    from workers.rl.config import TrainConfig

    return TypeAdapter(TrainConfig)


def training_option_fields() -> tuple[dataclasses.Field[Any], ...]:
    """The learner's settings (`TrainConfig`'s fields), for forms that offer them as overrides.

    The API reads them through here: it may import the job parameters, not the learner.
    """
    from workers.rl.config import TrainConfig

    return dataclasses.fields(TrainConfig)


def checked_overrides(options: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """`overrides` as the learner's config reads them; ValueError naming what is wrong."""
    from pydantic import ValidationError

    from workers.rl.config import TrainConfig

    known = {f.name for f in dataclasses.fields(TrainConfig)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ValueError(f"unknown training options {unknown}; known: {', '.join(sorted(known))}")
    try:
        config = _train_config_adapter().validate_python(options)
    except ValidationError as exc:
        problems = "; ".join(
            f"{'.'.join(str(p) for p in e['loc']) or 'together'}: "
            + e["msg"].removeprefix("Value error, ")
            for e in exc.errors(include_url=False)
        )
        raise ValueError(f"bad training options: {problems}") from None
    full = config.to_dict()
    return {k: full[k] for k in overrides}


PARAMS: dict[str, type[JobParams]] = {
    "demos": DemosParams,
    "import": ImportParams,
    "gp-fit": GPFitParams,
    "train": TrainParams,
    "evaluate": EvaluateParams,
}
