"""A profile -> the study's trainings and evaluations, as plain data.

Every training is a set of `TrainConfig` overrides on the profile's base; a variant that
needs a learner option that does not exist yet (`requires`, e.g. `sensor_range_m` for the
field-of-view test) stays in the plan, marked skipped with the reason, so the report lists
what was not run instead of leaving it out silently.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from typing import Any, Literal

from workers.reproduce.profiles import (
    LONG_SENSOR_RANGE_M,
    PAPER_SENSOR_RANGE_M,
    TRAIN_LAYOUT_POOL,
    Profile,
)

Mode = Literal["deterministic", "stochastic"]
MODES: tuple[Mode, Mode] = ("deterministic", "stochastic")

# The study's groups of trainings: (reward mode, policy, further overrides, TrainConfig
# fields they need, what the group is for).
GROUPS: dict[str, tuple[Mode, str, dict[str, Any], tuple[str, ...], str]] = {
    "deterministic": (
        "deterministic",
        "gaussian",
        {},
        (),
        "deterministic reward + single Gaussian (paper Figs 7-8)",
    ),
    "stochastic": (
        "stochastic",
        "mdn",
        {},
        (),
        "stochastic reward + 3-Gaussian mixture (paper Figs 9-10)",
    ),
    "fov-long": (
        "stochastic",
        "mdn",
        {"sensor_range_m": LONG_SENSOR_RANGE_M},
        ("sensor_range_m",),
        f"field of view {LONG_SENSOR_RANGE_M:.0f} m instead of "
        f"{PAPER_SENSOR_RANGE_M:.0f} m (paper Fig 11 hypothesis)",
    ),
    "fov-lookahead": (
        "stochastic",
        "mdn",
        {"lookahead_features": True},
        ("lookahead_features",),
        "look-ahead features: curvature ahead, distance to the next barricade "
        "beyond the sensor (Fig 11 hypothesis)",
    ),
    "abl-gaussian": (
        "stochastic",
        "gaussian",
        {},
        (),
        "ablation: single Gaussian instead of the mixture",
    ),
    "abl-fixed-batch": (
        "stochastic",
        "mdn",
        {"dynamic_batch": False},
        (),
        "ablation: fixed batch size instead of Algorithm 1",
    ),
    "abl-no-rsi": (
        "stochastic",
        "mdn",
        {"rsi": False},
        (),
        "ablation: no reference state initialisation",
    ),
    "generalization": (
        "stochastic",
        "mdn",
        {"layout_pool": list(TRAIN_LAYOUT_POOL)},
        ("layout_pool",),
        "layouts drawn anew each episode from paper17 and the three generators (issue 14)",
    ),
}
ABLATIONS = ("abl-gaussian", "abl-fixed-batch", "abl-no-rsi")
FOV_GROUPS = ("fov-long", "fov-lookahead")
# Which agents drive the new roads: the paper compared deterministic and stochastic reward
# there; the layout-pool agent is the attempt to pass every barricade.
GENERALIZING_GROUPS = ("deterministic", "stochastic", "generalization")


@dataclass(frozen=True)
class TrainingSpec:
    id: str  # e.g. "stochastic-s1": a folder name and the run's name in the service
    group: str
    seed: int
    overrides: dict[str, Any]  # TrainConfig fields (besides the profile's base)
    requires: tuple[str, ...] = ()
    label: str = ""
    skipped: str | None = None  # why it is not run (None: it runs)


@dataclass(frozen=True)
class EvalSpec:
    training: str  # TrainingSpec.id
    mode: Mode
    rounds: int
    stage: Literal["evaluate", "generalize"]
    track: str | None = None  # None: the training's own
    layout: str | None = None
    layout_seed: int | None = None
    random_starts: bool = False
    skipped: str | None = None

    @property
    def id(self) -> str:
        where = "own" if self.track is None else f"{self.track}-{self.layout}-{self.layout_seed}"
        return f"{self.training}.{self.mode}.{where}"


@dataclass
class Plan:
    profile: Profile
    trainings: list[TrainingSpec]
    evaluations: list[EvalSpec] = field(default_factory=list)

    def training(self, training_id: str) -> TrainingSpec:
        for t in self.trainings:
            if t.id == training_id:
                return t
        raise KeyError(training_id)

    def runnable_trainings(self) -> list[TrainingSpec]:
        return [t for t in self.trainings if t.skipped is None]

    def runnable_evaluations(self, stage: str | None = None) -> list[EvalSpec]:
        return [
            e for e in self.evaluations if e.skipped is None and (stage is None or e.stage == stage)
        ]

    def to_dict(self) -> dict[str, Any]:
        return {
            "profile": self.profile.to_dict(),
            "trainings": [t.__dict__ | {"requires": list(t.requires)} for t in self.trainings],
            "evaluations": [e.__dict__ | {"id": e.id} for e in self.evaluations],
        }


def base_overrides(profile: Profile) -> dict[str, Any]:
    """The TrainConfig fields that every training of the profile shares."""
    return {
        "total_steps": profile.total_steps,
        "num_envs": profile.num_envs,
        "expert_seed": profile.expert_seed,
        "hidden_sizes": list(profile.hidden_sizes),
        **profile.extra,
    }


def training_spec(group: str, seed: int) -> TrainingSpec:
    mode, policy, extra, requires, label = GROUPS[group]
    overrides = {"reward": {"mode": mode}, "policy": policy, "seed": seed, **extra}
    return TrainingSpec(f"{group}-s{seed}", group, seed, overrides, requires, label)


def _trainings(profile: Profile) -> list[TrainingSpec]:
    out: list[TrainingSpec] = []
    seen: set[str] = set()

    def add(group: str, seeds: Iterable[int]) -> None:
        for seed in seeds:
            spec = training_spec(group, seed)
            if spec.id not in seen:
                seen.add(spec.id)
                out.append(spec)

    add("deterministic", profile.seeds)
    add("stochastic", profile.seeds)
    for g in FOV_GROUPS:
        add(g, profile.fov_seeds)
    if profile.ablation_seeds:
        add("stochastic", profile.ablation_seeds)  # the ablations' baseline, same seeds
        for g in ABLATIONS:
            add(g, profile.ablation_seeds)
    add("generalization", profile.generalization_seeds)
    return out


def build_plan(profile: Profile, config_fields: Iterable[str] | None = None) -> Plan:
    """The plan of a profile; `config_fields`: the TrainConfig fields that exist (default:
    read from `workers.rl.config`), so variants needing a missing one are skipped."""
    known = set(config_fields) if config_fields is not None else train_config_fields()
    trainings = []
    for t in _trainings(profile):
        missing = [f for f in t.requires if f not in known]
        if missing:
            t = replace(t, skipped=f"the learner has no option {', '.join(missing)} yet")
        trainings.append(t)
    plan = Plan(profile, trainings)
    for t in trainings:
        for mode in MODES:
            plan.evaluations.append(
                EvalSpec(t.id, mode, profile.eval_rounds, "evaluate", skipped=t.skipped)
            )
    for t in trainings:
        if t.group not in GENERALIZING_GROUPS:
            continue
        for layout in profile.gen_layouts:
            for layout_seed in profile.gen_layout_seeds:
                for mode in MODES:
                    plan.evaluations.append(
                        EvalSpec(
                            t.id,
                            mode,
                            profile.gen_rounds,
                            "generalize",
                            profile.gen_track,
                            layout,
                            layout_seed,
                            profile.gen_random_starts,
                            t.skipped,
                        )
                    )
    return plan


def train_config_fields() -> set[str]:
    import dataclasses

    from workers.rl.config import TrainConfig

    return {f.name for f in dataclasses.fields(TrainConfig)}


def train_config_dict(plan: Plan, spec: TrainingSpec) -> dict[str, Any]:
    """The TrainConfig.from_dict input of a training: the profile's base + its overrides."""
    return {**base_overrides(plan.profile), **spec.overrides}
