"""The study's profiles as data: what `drivelab reproduce --profile NAME` runs.

A profile names sizes (steps, seeds, rounds, layout seeds) and which parts of the study run;
`workers.reproduce.plan` turns it into trainings and evaluations. Nothing here executes.

- `quick`: the whole chain end to end in minutes (tiny trainings: the agents are not
  trained, so their numbers only show that every stage runs; the report says so);
- `compare`: the paper's deterministic-vs-stochastic comparison with 3 seeds, usually on
  the training benchmark's checkpoints (`--trained`);
- `paper`: the paper's study and the issue's additions: 3 seeds of each main agent, 7
  rounds, the field-of-view variants, the ablations with 2 seeds, generalization on
  `gen314` with the three obstacle distributions and 5 layout seeds each.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from workers.errors import UserError

PAPER_EVAL_ROUNDS = 7  # the paper drove seven rounds after training
PAPER_SENSOR_RANGE_M = 300.0  # the paper's field of view
LONG_SENSOR_RANGE_M = 600.0  # the longer field of view of the Fig 11 test (twice the paper's)
GEN_TRACK = "gen314"  # the paper's 3.14 km generalization road
GEN_LAYOUTS = ("alternating", "gaussian", "clusters")  # the paper's three distributions
TRAIN_LAYOUT_POOL = ("paper17", "alternating", "gaussian", "clusters")  # issue 14


@dataclass(frozen=True)
class Profile:
    name: str
    description: str
    # demos: the synthetic participants' session the expert is chosen from
    demo_participants: int  # of the synthetic profiles, in order (the paper: 4 people)
    demo_rounds: int  # recorded rounds per participant (the paper: 8)
    demo_practice_rounds: int  # left out of the fits (the paper: 2)
    expert_seed: int
    # trainings
    total_steps: int  # env steps of each training
    num_envs: int  # parallel cars of each training
    seeds: tuple[int, ...]  # of each main agent (deterministic, stochastic)
    ablation_seeds: tuple[int, ...]  # of each ablation variant; () leaves them out
    fov_seeds: tuple[int, ...]  # of the field-of-view variants; () leaves them out
    generalization_seeds: tuple[int, ...]  # of the layout-pool training; () leaves it out
    hidden_sizes: tuple[int, ...] = (600, 600)  # the paper's actor
    # evaluations
    eval_rounds: int = PAPER_EVAL_ROUNDS
    scorecard: bool = False  # rank among the reference drivers (minutes the first time)
    gen_track: str = GEN_TRACK
    gen_layouts: tuple[str, ...] = GEN_LAYOUTS
    gen_layout_seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    gen_rounds: int = 1  # rounds per generalization drive (each layout seed is a new road)
    gen_random_starts: bool = False
    # The human band on a new road: the synthetic expert drives it first (minutes per road,
    # cached); False counts barricades and collisions only.
    gen_human_band: bool = True
    extra: dict[str, Any] = field(default_factory=dict)  # further TrainConfig fields for all

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        for k, v in d.items():
            if isinstance(v, tuple):
                d[k] = list(v)
        return d

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Profile:
        """The profile a study stored (`to_dict`): its lists are tuples again."""
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})


QUICK = Profile(
    name="quick",
    description=(
        "a small version end to end (two tiny trainings of 2,048 steps, 2 rounds, the three "
        "obstacle distributions on gen314 without the human band there): shows that every "
        "stage runs, not the paper's results"
    ),
    demo_participants=2,
    demo_rounds=2,
    demo_practice_rounds=1,
    expert_seed=0,
    total_steps=2_048,
    num_envs=16,  # the paper profile's, so the measured step rate carries over to its estimate
    seeds=(1,),
    ablation_seeds=(),
    fov_seeds=(1,),
    generalization_seeds=(),
    eval_rounds=2,
    gen_layout_seeds=(0,),
    gen_rounds=1,
    gen_human_band=False,
)

PAPER = Profile(
    name="paper",
    description=(
        "the paper's study: deterministic reward + single Gaussian and stochastic reward + "
        "mixture, 3 seeds each, 7 rounds; field of view 300 m vs 600 m; ablations with 2 "
        "seeds; generalization on gen314 with 3 distributions x 5 layout seeds"
    ),
    demo_participants=4,
    demo_rounds=8,
    demo_practice_rounds=2,
    expert_seed=0,
    total_steps=3_000_000,
    num_envs=16,
    seeds=(1, 2, 3),
    ablation_seeds=(1, 2),
    fov_seeds=(1, 2, 3),
    generalization_seeds=(1, 2, 3),
    eval_rounds=PAPER_EVAL_ROUNDS,
    scorecard=True,
    gen_rounds=1,
    gen_random_starts=False,
    # Its trainings run one at a time on a machine of their own: the update may use both
    # cores while the simulator idles (README, "Reproducing the paper": the estimate).
    extra={"update_threads": 2},
)

# The paper's main comparison at the size of a 2-core machine. Its trainings are meant to be
# the training benchmark's (`--trained ID=CHECKPOINT`: a wall-clock budget, two stages and
# a validated checkpoint, which a step count cannot express); without them it trains each
# agent for `total_steps` with the default learner.
COMPARE = Profile(
    name="compare",
    description=(
        "the paper's main comparison: deterministic reward + single Gaussian against "
        "stochastic reward + mixture, 3 seeds each, 7 rounds on the training road, then "
        "gen314 with the three distributions x 3 layout seeds (barricades only, 1 round); "
        "the field-of-view test (a 600 m sensor, and the look-ahead features, each with "
        "the stochastic reward + mixture and the same 3 seeds); the ablations (single "
        "Gaussian, fixed batch, no RSI: stochastic reward, seeds 1-2, against the mixture's "
        "same seeds); no layout-pool training"
    ),
    demo_participants=4,
    demo_rounds=8,
    demo_practice_rounds=2,
    expert_seed=0,
    total_steps=1_000_000,  # about the benchmark's 28 minutes here
    num_envs=16,
    seeds=(1, 2, 3),
    ablation_seeds=(1, 2),
    fov_seeds=(1, 2, 3),
    generalization_seeds=(),
    eval_rounds=PAPER_EVAL_ROUNDS,
    scorecard=False,  # the benchmark scores its agents; here only the paper's measures
    gen_layout_seeds=(0, 1, 2),
    gen_rounds=1,
    gen_human_band=False,  # a road expert per layout seed costs minutes each
)

PROFILES: dict[str, Profile] = {p.name: p for p in (QUICK, COMPARE, PAPER)}


def get_profile(name: str) -> Profile:
    if name not in PROFILES:
        raise UserError(f"unknown profile {name!r}; choose one of: {', '.join(PROFILES)}")
    return PROFILES[name]
