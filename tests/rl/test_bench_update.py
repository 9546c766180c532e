"""`drivelab bench update`: one PPO update timed in fp32 and in bf16, in the same run."""

from __future__ import annotations

from pathlib import Path

import pytest

from workers.cli.bench import BENCHMARKS
from workers.rl.bench_update import cpu_bf16_flags, main


def test_reports_both_precisions_and_their_ratio(capsys: pytest.CaptureFixture[str]) -> None:
    report = main(["--batch", "64", "--repeats", "2"])
    assert len(report["fp32_runs_s"]) == len(report["bf16_runs_s"]) == 2
    assert report["fp32_s"] > 0 and report["bf16_s"] > 0
    assert report["bf16_over_fp32"] == pytest.approx(report["bf16_s"] / report["fp32_s"])
    assert report["epochs"] == 5 and report["minibatch"] == 256  # the paper's update
    assert capsys.readouterr().out.strip().splitlines()[-1].startswith("{")
    assert BENCHMARKS["update"] == "workers.rl.bench_update"


def test_reads_native_bf16_from_the_cpu_flags(tmp_path: Path) -> None:
    info = tmp_path / "cpuinfo"
    info.write_text("flags\t\t: fpu sse avx512f avx512_bf16 amx_tile\n")
    assert cpu_bf16_flags(info) == ["avx512_bf16"]
    info.write_text("flags\t\t: fpu sse avx512f\n")
    assert cpu_bf16_flags(info) == []
    assert cpu_bf16_flags(tmp_path / "missing") == []


def test_bad_sizes_are_a_usage_error() -> None:
    with pytest.raises(SystemExit) as e:
        main(["--batch", "0"])
    assert e.value.code == 2
