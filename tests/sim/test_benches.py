"""The simulator's speed benchmarks run, report what they say, and refuse bad options."""

from __future__ import annotations

import json

import numba as nb
import pytest

from workers.sim import bench_pool, bench_threads


def test_pool_bench_counts_the_roads_the_cars_hold(capsys: pytest.CaptureFixture[str]) -> None:
    result = bench_pool.main(["--seconds", "0.3", "--sizes", "1,4"])
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1]) == result
    rows = result["pooled"]
    assert [r["roads"] for r in rows] == [1, 4]  # type: ignore[index]
    assert rows[0]["roads_held"] == 1.0  # type: ignore[index]
    assert 1.0 < rows[1]["roads_held"] <= 4.0  # type: ignore[index]
    assert all(r["steps_per_s"] > 0 for r in rows)  # type: ignore[union-attr]
    assert len(set(bench_pool.pool(190))) == 190  # distinct roads, the paper's first
    assert bench_pool.pool(190)[0] == bench_pool.Road("paper", "paper17")


def test_threads_bench_measures_both_settings_idle_and_loaded(
    capsys: pytest.CaptureFixture[str],
) -> None:
    result = bench_threads.main(["--seconds", "0.4", "--busy", "1"])
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1]) == result
    for part in ("idle", "beside_busy"):
        row = result[part]
        assert row["one_thread"] > 0 and row["all_threads"] > 0  # type: ignore[index]
        assert row["ratio_one_to_all"] == pytest.approx(  # type: ignore[index]
            row["one_thread"] / row["all_threads"],
            abs=0.01,  # type: ignore[index]
        )
    nb.set_num_threads(nb.config.NUMBA_NUM_THREADS)


@pytest.mark.parametrize(
    ("module", "argv", "message"),
    [
        (bench_pool, ["--sizes", "1,x"], "whole numbers"),
        (bench_pool, ["--sizes", "0"], "1 or more"),
        (bench_threads, ["--busy", "0"], "1 or more"),
    ],
)
def test_bad_options_are_one_line(
    module: object, argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exit_info:
        module.main(argv)  # type: ignore[attr-defined]
    assert exit_info.value.code == 2 and message in capsys.readouterr().err
