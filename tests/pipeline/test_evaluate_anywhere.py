"""Evaluation on any road: the shipped agent on gen314 with a seeded layout, random starts,
the per-barricade outcome in the API of the pipeline, the CLI and the job's parameters.

The default tests stand a flat band in for the new road's synthetic expert (driving it
takes minutes); the slow one drives the real expert and checks its cache.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import workers.pipeline.road_expert as road_expert
from workers.cli.evaluate import PRETRAINED
from workers.cli.main import main
from workers.pipeline.evaluation import evaluate_checkpoint, random_start

COUNT_KEYS = ("barricades_total", "barricades_passed", "barricades_hit")
ROW_KEYS = {"index", "station_m", "track_position_m", "passed", "hit", "curvature_1pm",
            "speed_kmh"}  # fmt: skip


def flat_band(track: str, *_args: Any, **_kw: Any) -> dict[str, Any]:
    import workers.sim as sim

    length = float(sim.get_track(track).length_m)
    n = int(np.ceil(length / 5.0))
    return {"grid_step_m": 5.0, "track_length_m": length, "D_mean": np.full(n, 3.0),
            "D_std": np.ones(n), "V_mean": np.full(n, 55.0), "V_std": np.full(n, 5.0),
            "source": "flat test band"}  # fmt: skip


@pytest.fixture
def no_expert_driving(monkeypatch: pytest.MonkeyPatch) -> list[tuple]:
    calls: list[tuple] = []

    def band(*args: Any, **kw: Any) -> dict[str, Any]:
        calls.append(args)
        return flat_band(*args)

    monkeypatch.setattr(road_expert, "road_band", band)
    return calls


def _consistent(s: dict[str, Any]) -> None:
    for key in COUNT_KEYS:
        assert isinstance(s[key], int), key
    assert s["barricades_passed"] + s["barricades_hit"] <= s["barricades_total"]
    assert s["barricades_hit"] <= s["collisions"]
    assert len(s["barricades"]) == s["barricades_total"]
    for row in s["barricades"]:
        assert set(row) >= ROW_KEYS
        assert not (row["passed"] and row["hit"])
        assert 0.0 <= row["curvature_1pm"] <= 1 / 90 + 1e-9  # gen314's sharpest: 90 m
    # Every attempt is told where it ended; those that failed count what they never met.
    assert len(s["attempts"]) == sum(s["end_reasons"].values())
    assert [a["reason"] for a in s["attempts"]].count("collision") == s["collisions"]
    assert s["barricades_missed"] == sum(a["barricades_ahead"] for a in s["attempts"])
    on_road = s["barricades_total"] + s["barricades_missed"]
    assert s["barricades_passed_of_road"] == pytest.approx(s["barricades_passed"] / on_road)


def test_the_shipped_agent_on_gen314_with_a_seeded_layout(no_expert_driving: list) -> None:
    ev = evaluate_checkpoint(PRETRAINED, 1, "deterministic", track="gen314", layout="gaussian",
                             layout_seed=3, fit_gp=False)  # fmt: skip
    assert (ev.track, ev.layout, ev.layout_seed) == ("gen314", "gaussian", 3)
    assert no_expert_driving == [("gen314", "gaussian", 3)]  # the new road's expert was asked
    s = ev.result.summary()
    _consistent(s)
    assert s["barricades_total"] >= 1
    # Every attempt ends somewhere: a collision is a hit of exactly one barricade.
    assert s["barricades_hit"] == s["collisions"]
    assert ev.result.band["source"] == "flat test band"


def test_the_checkpoints_own_road_keeps_its_band(
    no_expert_driving: list, monkeypatch: pytest.MonkeyPatch
) -> None:
    import workers.pipeline.evaluation as evaluation

    seen: dict[str, Any] = {}

    def fake_policy_eval(policy: Any, env: Any, band: dict[str, Any], *args: Any, **kw: Any) -> str:
        seen.update(band=band, track=env.track.name, layout=env.layout.name, kw=kw)
        return "measured"

    monkeypatch.setattr(evaluation, "evaluate_policy", fake_policy_eval)
    ev = evaluate_checkpoint(PRETRAINED, 1, fit_gp=False, random_starts=True)
    assert ev.result == "measured" and no_expert_driving == []
    assert seen["band"]["source"] == "checkpoint" and "human_gp" in seen["band"]
    assert (seen["track"], seen["layout"]) == ("paper", "paper17")
    # Both options reached the drive.
    assert (seen["kw"]["random_starts"], seen["kw"]["std_scale"]) == (True, 1.0)
    # Another layout on the same track is another road: its own expert's band.
    evaluate_checkpoint(PRETRAINED, 1, layout="clusters", layout_seed=2, fit_gp=False)
    assert no_expert_driving == [("paper", "clusters", 2)]
    assert seen["band"]["source"] == "flat test band"
    # Without the human band nothing is driven for it.
    evaluate_checkpoint(PRETRAINED, 1, track="gen314", human_band=False)
    assert len(no_expert_driving) == 1 and "D_mean" not in seen["band"]


def test_random_starts_on_a_new_road(no_expert_driving: list) -> None:
    ev = evaluate_checkpoint(PRETRAINED, 1, "deterministic", track="gen314",
                             layout="alternating", layout_seed=4, fit_gp=False,
                             random_starts=True, seed=5)  # fmt: skip
    starts = ev.result.attempt_starts
    assert starts and all(st["station_m"] > 0.0 for st in starts)  # not the start line
    assert [st["speed_kmh"] for st in starts] == pytest.approx([55.0] * len(starts), abs=0.5)
    s = ev.result.summary()
    _consistent(s)
    # The first round meets the barricades in driving order from its start, not the line's.
    length = ev.result.band["track_length_m"]
    ahead = [(r["station_m"] - starts[0]["station_m"]) % length
             for r in s["barricades"] if r["round"] == 0]  # fmt: skip
    assert ahead == sorted(ahead)


def test_random_starts_are_in_the_right_lane_at_a_human_speed_and_seeded() -> None:
    from workers.pipeline.evaluation import evaluation_env
    from workers.sim.start import RANDOM_CLEARANCE_M

    env = evaluation_env("gen314", "clusters", 2, 1)
    band = flat_band("gen314")
    band["V_mean"] = np.linspace(40.0, 80.0, len(band["V_mean"]))
    starts = [random_start(env, band, seed) for seed in range(20)]
    assert starts[3] == random_start(env, band, 3)
    stations = np.array([st["station_m"] for st in starts])
    assert np.unique(stations).size == 20
    assert all(st["track_position_m"] == 3.0 for st in starts)
    lane = np.full(20, 3.0)
    assert np.all(env.core.clearance(stations, lane) >= RANDOM_CLEARANCE_M)
    expected = np.interp(stations, np.arange(len(band["V_mean"])) * 5.0, band["V_mean"])
    assert [st["speed_kmh"] for st in starts] == pytest.approx(expected, abs=0.5)


def test_cli_json_on_another_road(no_expert_driving: list, capsys: pytest.CaptureFixture) -> None:
    rc = main(["evaluate", "--pretrained", "--track", "gen314", "--layout", "alternating",
               "--layout-seed", "1", "--rounds", "1", "--no-scorecard", "--json"])  # fmt: skip
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert (out["track"], out["layout"], out["layout_seed"]) == ("gen314", "alternating", 1)
    _consistent(out)


def test_cli_unknown_track_is_one_line_naming_the_choices(
    capsys: pytest.CaptureFixture[str],
) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["evaluate", "--pretrained", "--track", "nowhere"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert "nowhere" in err and "gen314" in err and "paper" in err
    # The Python API says the same in one UserError.
    from workers.errors import UserError

    with pytest.raises(UserError, match="gen314"):
        evaluate_checkpoint(PRETRAINED, 1, track="nowhere")


def test_the_job_parameters_take_random_starts_and_refuse_a_bad_track() -> None:
    from pydantic import ValidationError

    from workers.jobs.params import EvaluateParams

    p = EvaluateParams(run_id=1, track="gen314", layout="clusters", layout_seed=4,
                       random_starts=True)  # fmt: skip
    assert p.random_starts is True and EvaluateParams(run_id=1).random_starts is False
    default = EvaluateParams(run_id=1)
    assert default.human_band is True and default.scorecard is False
    assert EvaluateParams(run_id=1, human_band=False, scorecard=True).human_band is False
    with pytest.raises(ValidationError, match="gen314"):
        EvaluateParams(run_id=1, track="nowhere")


@pytest.mark.slow
def test_the_new_roads_expert_is_driven_once_then_cached(tmp_path: Path) -> None:
    """The real synthetic expert of gen314/gaussian/0: the participant chosen on the
    paper's road, driven once (minutes), then read from the cache."""
    ev = evaluate_checkpoint(PRETRAINED, 1, track="gen314", layout="gaussian", layout_seed=0,
                             fit_gp=False, cache_dir=tmp_path)  # fmt: skip
    band = ev.result.band
    assert band["source"].startswith("synthetic expert on gen314/gaussian/0")
    assert band["track_length_m"] == pytest.approx(3163.08, abs=0.1)
    meta = road_expert.cached_meta("gen314", "gaussian", 0, 0, tmp_path / "experts")
    assert meta is not None and meta["synthetic"] and meta["rounds"] == 8
    # The expert's mean speed and lane follow the new road: not the flat band.
    assert 20.0 < float(np.mean(band["V_mean"])) < 100.0
    assert float(np.ptp(band["D_mean"])) > 3.0  # it changes lanes round the barricades
    again = evaluate_checkpoint(PRETRAINED, 1, track="gen314", layout="gaussian",
                                layout_seed=0, fit_gp=False, cache_dir=tmp_path)  # fmt: skip
    assert np.array_equal(again.result.band["V_mean"], band["V_mean"])
    assert again.result.summary()["barricades"] == ev.result.summary()["barricades"]


def test_the_evaluate_job_on_a_new_road_stores_barricades_and_the_scorecard(
    no_expert_driving: list, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """The job (thus POST /api/runs/{id}/evaluations) on gen314 with random starts and the
    scorecard (known rows stand in for the reference drivers)."""
    import hashlib
    import shutil
    import threading

    from sqlalchemy import select

    import workers.pipeline.scorecard as scorecard_mod
    from backend.crud import create_experiment, create_job, create_run
    from backend.schemas import EvaluationOut, RunIn
    from db import open_database
    from db.models import Checkpoint, Evaluation, Job
    from workers.runner.local import WorkerSettings, worker_loop

    rows = [{"driver": "agent (deterministic)", "kind": "agent", "rank": 1, "score": 0.5}]
    monkeypatch.setattr(scorecard_mod, "evaluation_scorecard",
                        lambda *a, **k: ({"score": 0.5}, rows))  # fmt: skip
    database = open_database(f"sqlite:///{tmp_path / 'drivelab.db'}")
    path = "runs/pretrained.pt"
    (database.artifact_dir / "runs").mkdir(parents=True, exist_ok=True)
    shutil.copy(PRETRAINED, database.artifact_dir / path)
    data = PRETRAINED.read_bytes()
    with database.write() as s:
        exp = create_experiment(s, "anywhere")
        run, train_job = create_run(s, exp.id, RunIn(name="pretrained", config={}))
        train_job.status = "succeeded"  # the shipped checkpoint stands in for its training
        s.add(Checkpoint(run_id=run.id, step=1, path=path, size_bytes=len(data),
                         sha256=hashlib.sha256(data).hexdigest()))  # fmt: skip
        run_id = run.id
        create_job(s, "evaluate", {"run_id": run_id, "rounds": 1, "track": "gen314",
                                   "layout": "gaussian", "layout_seed": 2,
                                   "random_starts": True, "scorecard": True})  # fmt: skip
    fast = WorkerSettings(exit_when_idle=True, poll_s=0.05, tick_s=0.05, heartbeat_s=0.3)
    worker_loop(database, "w", threading.Event(), fast)
    with database.read() as s:
        job = s.scalars(select(Job).where(Job.kind == "evaluate")).one()
        assert job.status == "succeeded", job.error
        ev = EvaluationOut.model_validate(s.scalars(select(Evaluation)).one())
    database.dispose()
    band = ev.similarity["band"]
    _consistent(band)
    assert ev.similarity["scorecard"] == rows and band["score"] == 0.5
    assert no_expert_driving == [("gen314", "gaussian", 2)]
