"""The judge per channel finds the channel that differs, and only that one."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from tests.gp.test_judge import LENGTH_M, _driver
from workers.gp.judge import Trace
from workers.pipeline import judge_channels
from workers.pipeline.judge_channels import SUBSETS, judge_by_channel


def _run(trace: Trace, name: str = "x", kind: str = "agent") -> SimpleNamespace:
    return SimpleNamespace(driver=name, kind=kind, station_in_lap=trace.station_in_lap,
                           round_ids=trace.round_ids, channels=lambda: trace.channels)  # fmt: skip


def _ctx() -> SimpleNamespace:
    reference, fit = _run(_driver(0.1, 12, 2)), _run(_driver(0.1, 12, 3))
    return SimpleNamespace(judge_reference=reference, expert_fit=fit, track_length_m=LENGTH_M)


def test_a_jittery_torque_is_told_by_the_torque_alone() -> None:
    t = _driver(0.1, 12, 1)
    rng = np.random.default_rng(7)
    t.channels["torque"] = t.channels["torque"] + 0.2 * rng.normal(size=t.station_in_lap.size)
    acc = judge_by_channel(_run(t), _ctx())
    assert list(acc) == [name for name, _ in SUBSETS]
    assert acc["torque"] > 0.9 and acc["steering+torque"] > 0.9 and acc["all"] > 0.9
    # The same process in every other channel: near chance.
    for name in ("D", "V", "steering", "D+V"):
        assert acc[name] < 0.7, (name, acc[name])


def test_a_driver_without_controls_has_no_control_columns() -> None:
    t = _driver(0.1, 12, 1)
    t.channels = {"D": t.channels["D"], "V": t.channels["V"]}
    acc = judge_by_channel(_run(t, kind="static"), _ctx())
    assert acc["steering"] is None and acc["all"] is None and acc["D"] is not None
    one_round = _driver(0.1, 1, 1)  # too few windows: no number, no error
    assert set(judge_by_channel(_run(one_round), _ctx()).values()) == {None}


def test_the_table_and_the_cli_refusals(tmp_path: Path, capsys) -> None:
    row = {"driver": "agent (deterministic)", "kind": "agent",
           **{name: 0.5 for name, _ in SUBSETS}, "torque": None}  # fmt: skip
    lines = judge_channels.table([row]).splitlines()
    assert lines[0].startswith("| driver | kind | D | V |") and len(lines) == 3
    cells = ["50.0 %"] * 3 + ["—"] + ["50.0 %"] * 3
    assert lines[2] == "| agent (deterministic) | agent | " + " | ".join(cells) + " |"
    with pytest.raises(SystemExit):
        judge_channels.main([str(tmp_path / "missing.pt")])
    assert "no checkpoint at" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        judge_channels.main([str(tmp_path / "missing.pt"), "--rounds", "1"])
    assert "--rounds" in capsys.readouterr().err


def test_mean_abs_step_counts_steps_within_rounds_only() -> None:
    # Two rounds of a ramp rising 0.5 per step; the jump between the rounds (9.5 -> 0) is
    # not a step of the driving.
    ramp = 0.5 * np.arange(20.0)
    run = SimpleNamespace(
        round_ids=np.repeat([0, 1], 20),
        channels=lambda: {"D": np.concatenate([ramp, ramp]), "V": np.full(40, 80.0)},
    )
    steps = judge_channels.mean_abs_step(run)
    assert steps["D"] == pytest.approx(0.5) and steps["V"] == 0.0
    assert steps["steering"] is None and steps["torque"] is None  # a static reference's
    lines = judge_channels.step_table([{"driver": "x", "kind": "static", "mean_abs_step": steps}])
    assert lines.splitlines()[2] == "| x | static | 0.5000 | 0.0000 | — | — |"


def test_by_feature_finds_the_jitter_in_the_steps_of_the_torque() -> None:
    t = _driver(0.1, 12, 1)
    rng = np.random.default_rng(7)
    t.channels["torque"] = t.channels["torque"] + 0.2 * rng.normal(size=t.station_in_lap.size)
    acc = judge_channels.judge_by_feature(_run(t), _ctx())
    assert set(acc) == {"D", "V", "steering", "torque"}
    assert acc["torque"]["mean_abs_step"] > 0.9 and acc["torque"]["std_step"] > 0.9
    assert acc["D"]["mean_abs_step"] < 0.7  # the same process in the other channels
    table = judge_channels.feature_table([{"driver": "x", "by_feature": acc}]).splitlines()
    assert table[0].startswith("| driver | channel | mean | std |") and len(table) == 6
