"""The plan of a profile: which trainings and evaluations, what is skipped and why."""

from __future__ import annotations

import pytest

from workers.errors import UserError
from workers.reproduce.plan import ABLATIONS, build_plan, train_config_dict
from workers.reproduce.profiles import PAPER, QUICK, get_profile
from workers.rl.config import TrainConfig

NONE_EXTRA: set[str] = set()  # a learner without the optional variants' options


def test_paper_plan_has_the_papers_study() -> None:
    plan = build_plan(PAPER, {"layout_pool", "sensor_range_m", "lookahead_features"})
    ids = [t.id for t in plan.trainings]
    assert len(ids) == len(set(ids))
    for group in ("deterministic", "stochastic", "fov-long", "generalization"):
        assert sorted(t.seed for t in plan.trainings if t.group == group) == [1, 2, 3]
    for group in ABLATIONS:
        assert sorted(t.seed for t in plan.trainings if t.group == group) == [1, 2]
    det = plan.training("deterministic-s1")
    assert det.overrides["reward"] == {"mode": "deterministic"}
    assert det.overrides["policy"] == "gaussian"
    assert plan.training("stochastic-s2").overrides["policy"] == "mdn"
    # Every training: both modes on its own road, 7 rounds.
    own = plan.runnable_evaluations("evaluate")
    assert len(own) == 2 * len(plan.trainings) and {e.rounds for e in own} == {7}
    # Generalization: 3 agent groups x 3 seeds x 3 layouts x 5 layout seeds x 2 modes.
    gen = plan.runnable_evaluations("generalize")
    assert len(gen) == 3 * 3 * 3 * 5 * 2
    assert {e.track for e in gen} == {"gen314"}
    assert {e.layout for e in gen} == {"alternating", "gaussian", "clusters"}


def test_variants_without_a_learner_option_are_skipped_with_the_reason() -> None:
    plan = build_plan(PAPER, NONE_EXTRA)
    fov = [t for t in plan.trainings if t.group == "fov-long"]
    assert fov and all("sensor_range_m" in (t.skipped or "") for t in fov)
    assert all(t.skipped for t in plan.trainings if t.group == "generalization")
    assert all(t.skipped is None for t in plan.trainings if t.group == "deterministic")
    skipped_ids = {t.id for t in plan.trainings if t.skipped}
    assert not [e for e in plan.runnable_evaluations() if e.training in skipped_ids]


def test_the_real_learner_runs_every_group_incl_the_lookahead_one() -> None:
    plan = build_plan(PAPER)  # the fields of workers.rl.config.TrainConfig
    assert not [t.id for t in plan.trainings if t.skipped]
    look = [t for t in plan.trainings if t.group == "fov-lookahead"]
    assert sorted(t.seed for t in look) == [1, 2, 3]
    config = TrainConfig.from_dict(train_config_dict(plan, look[0]))
    assert config.lookahead_features is True and config.sensor_range_m == 300.0


def test_every_runnable_training_is_a_valid_train_config() -> None:
    plan = build_plan(PAPER)  # the real learner's fields
    for t in plan.runnable_trainings():
        config = TrainConfig.from_dict(train_config_dict(plan, t))
        assert config.total_steps == PAPER.total_steps and config.seed == t.seed
    quick = build_plan(QUICK)
    for t in quick.runnable_trainings():
        TrainConfig.from_dict(train_config_dict(quick, t))


def test_quick_is_small() -> None:
    plan = build_plan(QUICK, NONE_EXTRA)
    steps = QUICK.total_steps * len(plan.runnable_trainings())
    assert steps <= 40_000  # about a minute of training each on 2 cores
    assert QUICK.eval_rounds <= 2


def test_unknown_profile_is_a_user_error() -> None:
    with pytest.raises(UserError, match="quick"):
        get_profile("full")
