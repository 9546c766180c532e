"""The scorecard on synthetic drivers with known answers (a short closed track, no sim)."""

from __future__ import annotations

import json
from collections.abc import Iterator

import numpy as np
import pytest

from workers.gp import judge
from workers.gp.driver import DriverGP
from workers.pipeline.references import DriverRun, static_runs
from workers.pipeline.scorecard import ScorecardContext, rank, scorecard, table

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


@pytest.fixture(scope="module", autouse=True)
def small_judge() -> Iterator[None]:
    """A smaller forest: these cases are far apart or identical (keeps the tests quick)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(judge, "N_TREES", 25)
        yield


@pytest.fixture(scope="module")
def rows(ctx: ScorecardContext) -> dict[str, dict]:
    """Every driver of these tests scored once (scoring fits a GP and trains the judge)."""
    crash = _run("crasher", "agent", seed=5, rounds=7)
    crash.collisions = 1
    lane, speed = static_runs(ctx.hetero, rounds=7)
    runs = [_run("held-out", "expert-heldout", seed=3, rounds=7),
            _run("wanderer", "participant", seed=4, wander=0.5, speed=90.0), crash, lane,
            speed]  # fmt: skip
    ranked = scorecard(runs, ctx)
    return {r["driver"]: r for r in ranked} | {"_ranked": ranked}  # type: ignore[dict-item]


def test_a_new_session_of_the_expert_scores_like_the_expert(rows: dict) -> None:
    row = rows["held-out"]
    assert row["D_in_band_hetero"] > 0.9 and row["V_in_band_hetero"] > 0.9
    assert abs(row["speed_bias_kmh"]) < 2.0
    assert 0.4 < row["D_var_ratio_median"] < 2.5
    assert row["c2st_ci95"][0] <= 0.6
    assert all(k in row for k in CONTRACT_KEYS)
    json.dumps(row)  # JSON-ready: no numpy scalars, no NaN


def test_a_wandering_fast_driver_scores_worse_and_is_caught(rows: dict) -> None:
    good, bad = rows["held-out"], rows["wanderer"]
    assert bad["D_in_band_hetero"] < good["D_in_band_hetero"]
    assert bad["speed_bias_kmh"] == pytest.approx(10.0, abs=1.5)
    assert bad["V_in_band_hetero"] < 0.2
    assert bad["D_var_ratio_median"] > 5.0
    assert bad["c2st_accuracy"] > 0.9
    assert [r["driver"] for r in rank([bad, good])] == ["held-out", "wanderer"]


def test_static_references_have_no_lap_to_lap_variance(rows: dict) -> None:
    lane = next(r for r in rows["_ranked"] if r["driver"].startswith("constant lane"))
    speed = next(r for r in rows["_ranked"] if r["driver"].startswith("constant speed"))
    assert lane["kind"] == "static" and lane["D_var_ratio_median"] == pytest.approx(0.0)
    assert lane["c2st_channels"] == ["D", "V"] and lane["D_kl"] is None
    assert speed["V_var_ratio_median"] == pytest.approx(0.0)


def test_a_collision_ranks_last_and_the_table_lists_every_row(rows: dict) -> None:
    ranked = rows["_ranked"]
    assert ranked[-1]["driver"] == "crasher" and ranked[0]["rank"] == 1
    text = table(ranked)
    assert "crasher" in text and "held-out" in text and "synthetic" in text


def test_an_evaluation_gets_the_contract_keys(
    ctx: ScorecardContext, monkeypatch: pytest.MonkeyPatch
) -> None:
    import workers.pipeline.scorecard as sc
    from workers.pipeline.evaluation import EvalResult

    monkeypatch.setattr(sc, "reference_context", lambda *a, **k: ctx)
    run = _run("agent", "agent", seed=6, rounds=7)
    trace = {"s": run.station_in_lap, "station_in_lap": run.station_in_lap, "D": run.D,
             "V": run.V, "steering": run.steering, "torque": run.torque}  # fmt: skip
    nan = float("nan")
    res = EvalResult(7, 0, {"rounds_completed": 1}, run.D.size, nan, nan, nan, nan, nan,
                     trace, np.zeros(run.D.size, np.int64))  # fmt: skip
    res.scorecard_flat, res.scorecard = sc.evaluation_scorecard(
        [("agent (deterministic)", res)], "paper", "paper17", None
    )
    out = res.summary()
    for key in ("D_in_band_hetero", "V_in_band_hetero", "D_var_ratio_median",
                "V_var_ratio_median", "c2st_accuracy", "scorecard"):  # fmt: skip
        assert key in out
    assert out["D_in_band_hetero"] > 0.8
    (row,) = out["scorecard"]
    assert row["driver"] == "agent (deterministic)" and row["kind"] == "agent"
    assert all(k in row for k in CONTRACT_KEYS)
