"""The CLI as one tool: user errors vs bugs, --debug, help lines, aliases, bench registry."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from workers.cli import main as cli_main
from workers.cli.main import build_parser, main
from workers.errors import UserError


def _all_parsers(parser: argparse.ArgumentParser, path: str = "drivelab"):
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                if sub is not parser:
                    yield from _all_parsers(sub, f"{path} {name}")


def test_every_flag_of_every_command_has_a_help_line() -> None:
    missing = [
        f"{path} {'/'.join(a.option_strings) or a.dest}"
        for path, parser in _all_parsers(build_parser())
        for a in parser._actions
        if not isinstance(a, argparse._SubParsersAction) and not (a.help or "").strip()
    ]
    assert not missing, "\n".join(missing)


def test_training_flags_come_from_the_training_config() -> None:
    from workers.rl.config import TrainConfig

    train = dict(_all_parsers(build_parser()))["drivelab train"]
    dests = {a.dest for a in train._actions}
    nested = {"reward"}  # a nested config: --mode and --set reward=...
    fields = {f.name for f in dataclasses.fields(TrainConfig)} - nested
    assert {f"cfg_{name}" for name in fields} <= dests
    args = build_parser().parse_args(
        ["train", "--steps", "64", "--no-rsi", "--hidden-sizes", "8", "8", "--target-kl", "none",
         "--rsi-speed-kmh", "40", "50", "--mode", "deterministic",
         "--layout-pool", "paper17,alternating", "--layout-pool-weights", "1,3",
         "--track-pool", "paper,gen314", "--track-pool-weights", "2,1",
         "--rsi-speed-mode", "expert"]
    )  # fmt: skip
    from workers.cli.train import config_from_args

    cfg = config_from_args(args)
    assert cfg.total_steps == 64 and cfg.rsi is False and cfg.hidden_sizes == (8, 8)
    assert cfg.target_kl is None and cfg.rsi_speed_kmh == (40.0, 50.0)
    assert cfg.reward.mode == "deterministic"
    assert cfg.layout_pool == ["paper17", "alternating"] and cfg.layout_pool_weights == [1.0, 3.0]
    assert cfg.track_pool == ["paper", "gen314"] and cfg.track_pool_weights == [2.0, 1.0]
    assert cfg.rsi_speed_mode == "expert"
    with pytest.raises(SystemExit):  # argparse's one-line message, not a traceback
        build_parser().parse_args(["train", "--layout-pool-weights", "1,x"])
    assert cfg.learning_rate == TrainConfig().learning_rate  # not given: the config's own


def test_a_user_mistake_is_one_line_and_a_bug_is_a_traceback(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    assert main(["evaluate", str(tmp_path / "nope.pt")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pass the path" in err
    with pytest.raises(UserError):
        main(["--debug", "evaluate", str(tmp_path / "nope.pt")])

    def buggy(_args: argparse.Namespace) -> int:
        return int(np.array([1.0, 2.0]).reshape(3))  # a ValueError from numpy: a bug

    real = cli_main.build_parser

    def patched(argv: list[str] | None = None) -> argparse.ArgumentParser:
        parser = real(argv)
        for _path, p in _all_parsers(parser):
            if p.prog.endswith("evaluate"):
                p.set_defaults(func=buggy)
        return parser

    monkeypatch.setattr(cli_main, "build_parser", patched)
    with pytest.raises(ValueError, match="reshape"):
        main(["evaluate", "x.pt"])


def test_run_is_serve(capsys: pytest.CaptureFixture[str]) -> None:
    parser = build_parser()
    run, serve = parser.parse_args(["run"]), parser.parse_args(["serve", "--port", "9"])
    assert run.func is serve.func and serve.port == 9 and run.port == 8000


def test_bench_runs_each_benchmark_of_the_registry(capsys: pytest.CaptureFixture[str]) -> None:
    import importlib

    from workers.cli.bench import BENCHMARKS

    assert {"sim", "gp", "rl", "api"} <= set(BENCHMARKS)
    for name, module in BENCHMARKS.items():
        assert callable(importlib.import_module(module).main), name
    with pytest.raises(SystemExit) as exc:
        main(["bench", "gp", "--help"])
    assert exc.value.code == 0 and "python -m workers.gp.bench" in capsys.readouterr().out


def test_demos_import_goes_to_drivelab_home(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from workers.human.csvio import write_drives
    from workers.human.drive import COLUMNS, Drive, DriveSource

    n = 50
    samples = {c: np.zeros(n) for c in COLUMNS}
    samples["t_s"] = np.arange(n) / 10.0
    samples["s_m"] = np.arange(n) * 2.0
    samples["D_m"] = np.full(n, 3.0)
    samples["V_kmh"] = np.full(n, 72.0)
    from workers.sim import get_track

    poses = np.array([get_track("paper").pose(float(x), 3.0) for x in samples["s_m"]])
    samples["x_m"], samples["y_m"], samples["heading_rad"] = poses.T
    csv = tmp_path / "mine.csv"
    write_drives([Drive("paper", "paper17", "someone", DriveSource.PERSON, 1, samples)], csv)
    home = tmp_path / "home"
    monkeypatch.setenv("DRIVELAB_HOME", str(home))
    assert main(["demos", "import", str(csv)]) == 0
    assert (home / "demos" / "mine.csv").is_file()
