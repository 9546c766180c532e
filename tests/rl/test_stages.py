"""A second training stage changes the reward and the step settings of a running training."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from tests.rl.conftest import make_toy_trainer, small_config
from workers.errors import UserError
from workers.rewards import RewardConfig
from workers.rl.callbacks import FunctionCallback
from workers.rl.config import TrainConfig
from workers.rl.stages import Stage, StageSwitch

SECOND = Stage("drivelab", {"learning_rate": 1e-4, "target_kl": 0.02})


def paper_config(**kw: Any) -> TrainConfig:
    return small_config(reward=RewardConfig.from_preset("paper"), **kw)


def test_the_deadline_switches_reward_step_size_and_kl_limit(tmp_path: Path) -> None:
    trainer = make_toy_trainer(paper_config(), tmp_path)
    rows: list[dict] = []
    switch = StageSwitch(SECOND, by_minutes=0.0)
    trainer.run(until_step=320, callbacks=[FunctionCallback(on_update=lambda t, r: rows.append(r)),
                                           switch])  # fmt: skip
    first, later = rows[0], rows[-1]
    # The first update ran in stage 0 (the switch comes after it), the later ones in stage 1.
    assert first["charts/stage"] == 0 and "rewards/cap_excess_torque" not in first
    assert first["charts/learning_rate"] == pytest.approx(3e-4)
    assert later["charts/stage"] == 1 and "rewards/cap_excess_torque" in later
    assert later["charts/learning_rate"] == pytest.approx(1e-4)
    assert trainer.hp.target_kl == 0.02 and trainer.config.reward.preset() == "drivelab"
    assert switch.switched is not None and switch.switched["reason"].startswith("deadline")
    assert switch.switched["env_steps"] == first["global_step"]


def test_offer_switches_once_and_only_when_ready(tmp_path: Path) -> None:
    trainer = make_toy_trainer(paper_config(), tmp_path)
    switch = StageSwitch(SECOND, by_minutes=60.0)
    assert not switch.offer(trainer, ready=False) and trainer.stage == 0
    assert switch.offer(trainer, ready=True) and trainer.stage == 1
    assert not switch.offer(trainer, ready=True) and trainer.stage == 1
    assert trainer.config.learning_rate == 1e-4
    assert "validation" in switch.switched["reason"]  # type: ignore[index]


def test_a_run_resumed_after_the_switch_trains_in_the_second_stage(tmp_path: Path) -> None:
    trainer = make_toy_trainer(paper_config(), tmp_path / "a")
    StageSwitch(SECOND, by_minutes=60.0).offer(trainer, ready=True)
    trainer.run(until_step=128)
    ckpt = trainer.save()

    resumed = make_toy_trainer(paper_config(), tmp_path / "b")
    resumed.load(ckpt)
    switch = StageSwitch(SECOND, by_minutes=60.0)
    resumed.run(until_step=256, callbacks=[switch])
    assert resumed.stage == 1 and resumed.config.reward.preset() == "drivelab"
    assert resumed.hp.target_kl == 0.02
    assert switch.switched is not None and switch.switched["reason"].startswith("resumed")


def test_a_stage_refuses_what_it_may_not_change() -> None:
    with pytest.raises(UserError, match="cannot change"):
        Stage(None, {"num_envs": 8})
    with pytest.raises(UserError, match="unknown reward preset"):
        Stage("nonsense")


def test_the_time_decay_runs_from_its_start_to_zero_at_its_end() -> None:
    cfg = small_config(lr_decay_start_minutes=10.0, lr_decay_end_minutes=30.0)
    assert [cfg.lr_decay_factor(m) for m in (0.0, 10.0, 20.0, 30.0, 40.0)] == [1, 1, 0.5, 0, 0]
    assert small_config(lr_decay_end_minutes=20.0).lr_decay_factor(5.0) == pytest.approx(0.75)
    assert small_config().lr_decay_factor(1e6) == 1.0
    with pytest.raises(UserError, match="needs lr_decay_end_minutes"):
        small_config(lr_decay_start_minutes=1.0)
    with pytest.raises(UserError, match="must be after"):
        small_config(lr_decay_start_minutes=5.0, lr_decay_end_minutes=5.0)


DECAYING = Stage("drivelab", {"learning_rate": 1e-4, "lr_decay_end_minutes": 4.0})


def test_a_decaying_stage_decays_from_the_switch_and_a_resume_keeps_its_start(
    tmp_path: Path,
) -> None:
    trainer = make_toy_trainer(paper_config(), tmp_path / "a")
    trainer.elapsed_s = 120.0  # the switch comes at 2 minutes of training
    StageSwitch(DECAYING, by_minutes=60.0).offer(trainer, ready=True)
    assert trainer.config.lr_decay_start_minutes == 2.0
    rows: list[dict] = []
    trainer.elapsed_s = 180.0  # halfway from the switch to the end
    trainer.run(until_step=trainer.global_step + 1,
                callbacks=[FunctionCallback(on_update=lambda t, r: rows.append(r))])  # fmt: skip
    assert rows[0]["charts/learning_rate"] == pytest.approx(0.5e-4)
    ckpt = trainer.save()

    resumed = make_toy_trainer(paper_config(), tmp_path / "b")
    resumed.load(ckpt)
    resumed.run(until_step=resumed.global_step + 1, callbacks=[StageSwitch(DECAYING, 60.0)])
    assert resumed.config.lr_decay_start_minutes == 2.0  # not the resume's 3 minutes
    assert resumed.config.lr_decay_end_minutes == 4.0


def test_a_decaying_stage_that_starts_after_its_end_is_refused(tmp_path: Path) -> None:
    trainer = make_toy_trainer(paper_config(), tmp_path)
    trainer.elapsed_s = 300.0
    with pytest.raises(UserError, match="after its step size should be 0"):
        StageSwitch(DECAYING, by_minutes=60.0).offer(trainer, ready=True)


def test_the_warm_up_raises_the_step_size_over_the_first_updates(tmp_path: Path) -> None:
    trainer = make_toy_trainer(small_config(lr_warmup_updates=4), tmp_path)
    rows: list[dict] = []
    trainer.run(until_step=640, callbacks=[FunctionCallback(on_update=lambda t, r: rows.append(r))])
    lrs = [r["charts/learning_rate"] for r in rows]
    assert len(lrs) >= 6
    assert lrs[:5] == pytest.approx([0.75e-4, 1.5e-4, 2.25e-4, 3e-4, 3e-4])
    with pytest.raises(UserError, match="lr_warmup_updates"):
        small_config(lr_warmup_updates=-1)
