"""The bench's second stage: its preset's reward, or the one `--second-reward` names."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from workers.rewards.config import preset_weights
from workers.rl import bench


def _args(preset: str, second_reward: str | None) -> argparse.Namespace:
    return argparse.Namespace(preset=preset, second_reward=second_reward, minutes=29.0,
                              switch_by=13.0)  # fmt: skip


def test_the_second_stage_takes_the_named_reward_preset() -> None:
    switch = bench.second_stage(_args("two-stage-annealed", "banded"))
    assert switch.stage.reward_preset == "banded"
    assert switch.stage.changes["lr_decay_end_minutes"] == 29.0
    assert "track_position_in_band" in preset_weights(switch.stage.reward_preset)
    default = bench.second_stage(_args("two-stage-annealed", None))
    assert default.stage.reward_preset == "shaped"
    assert bench.second_stage(_args("paper", None)) is None


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--preset", "paper", "--second-reward", "banded"], "needs a two-stage preset"),
        (["--preset", "two-stage", "--second-reward", "fancy"], "choose one of"),
    ],
)
def test_a_bad_second_reward_is_a_usage_error(
    argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exit_info:
        bench.main([*argv, "--out", str(tmp_path / "b")])
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "b").exists()
