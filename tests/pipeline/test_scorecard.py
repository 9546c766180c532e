"""The scorecard on synthetic drivers with known answers (a short closed track, no sim)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from workers.gp.driver import DriverGP
from workers.pipeline.references import DriverRun, static_runs
from workers.pipeline.scorecard import ScorecardContext, rank, score_run, scorecard, table

LENGTH_M = 600.0
CONTRACT_KEYS = ("driver", "kind", "D_in_band_hetero", "V_in_band_hetero", "speed_bias_kmh",
                 "c2st_accuracy", "collisions")  # fmt: skip


def _run(name: str, kind: str, seed: int, wander: float = 0.1, speed: float = 80.0,
         rounds: int = 8) -> DriverRun:  # fmt: skip
    rng = np.random.default_rng(seed)
    step = 80.0 / 3.6 / 10.0
    s1 = np.arange(0.0, LENGTH_M, step)
    s, ids, d, v, st, tq = [], [], [], [], [], []
    for r in range(rounds):
        w = np.convolve(rng.normal(0.0, 1.0, s1.size + 40), np.ones(40) / 40, "valid")[: s1.size]
        s.append(s1)
        ids.append(np.full(s1.size, r))
        d.append(3.0 + 0.5 * np.sin(2 * np.pi * s1 / LENGTH_M) + wander * w * 6.0)
        v.append(speed + rng.normal(0.0, 1.5) + 0.2 * rng.normal(0.0, 1.0, s1.size))
        st.append(np.gradient(d[-1]) * 0.5 + 0.002 * rng.normal(0.0, 1.0, s1.size))
        tq.append(0.3 + 0.02 * rng.normal(0.0, 1.0, s1.size))
    cat = np.concatenate
    return DriverRun(name, kind, cat(s), cat(ids), cat(d), cat(v), cat(st), cat(tq),
                     collisions=0, rounds_completed=rounds)  # fmt: skip


@pytest.fixture(scope="module")
def ctx() -> ScorecardContext:
    fit = _run("expert", "expert-heldout", seed=1)
    args = (fit.station_in_lap, fit.D, fit.V, fit.round_ids)
    hetero = DriverGP(LENGTH_M, noise="heteroscedastic").fit_arrays(*args)
    paper = DriverGP(LENGTH_M, noise="homoscedastic").fit_arrays(*args)
    return ScorecardContext(hetero, paper, fit, _run("judge", "expert-heldout", seed=2), [],
                            LENGTH_M)  # fmt: skip


def test_a_new_session_of_the_expert_scores_like_the_expert(ctx: ScorecardContext) -> None:
    row = score_run(_run("held-out", "expert-heldout", seed=3, rounds=7), ctx)
    assert row["D_in_band_hetero"] > 0.9 and row["V_in_band_hetero"] > 0.9
    assert abs(row["speed_bias_kmh"]) < 2.0
    assert 0.4 < row["D_var_ratio_median"] < 2.5
    assert row["c2st_ci95"][0] <= 0.6
    assert all(k in row for k in CONTRACT_KEYS)
    json.dumps(row)  # JSON-ready: no numpy scalars, no NaN


def test_a_wandering_fast_driver_scores_worse_and_is_caught(ctx: ScorecardContext) -> None:
    good = score_run(_run("held-out", "expert-heldout", seed=3, rounds=7), ctx)
    bad = score_run(_run("wanderer", "participant", seed=4, wander=0.5, speed=90.0), ctx)
    assert bad["D_in_band_hetero"] < good["D_in_band_hetero"]
    assert bad["speed_bias_kmh"] == pytest.approx(10.0, abs=1.5)
    assert bad["V_in_band_hetero"] < 0.2
    assert bad["D_var_ratio_median"] > 5.0
    assert bad["c2st_accuracy"] > 0.9
    rows = rank([bad, good])
    assert [r["driver"] for r in rows] == ["held-out", "wanderer"] and rows[0]["rank"] == 1


def test_static_references_have_no_lap_to_lap_variance(ctx: ScorecardContext) -> None:
    lane, speed = static_runs(ctx.hetero, rounds=7)
    row = score_run(lane, ctx)
    assert row["kind"] == "static" and row["D_var_ratio_median"] == pytest.approx(0.0)
    assert row["c2st_channels"] == ["D", "V"] and row["D_kl"] is None
    assert score_run(speed, ctx)["V_var_ratio_median"] == pytest.approx(0.0)


def test_a_collision_ranks_last_and_the_table_lists_every_row(ctx: ScorecardContext) -> None:
    crash = _run("crasher", "agent", seed=3, rounds=7)
    crash.collisions = 1
    rows = scorecard([crash, _run("agent", "agent", seed=5, rounds=7)], ctx)
    assert rows[-1]["driver"] == "crasher"
    text = table(rows)
    assert "crasher" in text and "agent" in text and "synthetic" in text
