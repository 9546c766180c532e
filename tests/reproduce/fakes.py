"""A StudyResults made up in memory (no driving), for the plan and report tests."""

from __future__ import annotations

import numpy as np

from workers.reproduce.plan import build_plan
from workers.reproduce.profiles import QUICK, Profile
from workers.reproduce.results import EvalOutcome, StudyResults, TrainingOutcome

LENGTH_M = 600.0
ALL_FIELDS = {"layout_pool", "sensor_range_m", "lookahead_features"}


def band(d_mean: float = 3.0, v_mean: float = 80.0) -> dict[str, np.ndarray]:
    s = np.arange(0.0, LENGTH_M, 5.0)
    return {
        "s_m": s,
        "D_mean": np.full(s.size, d_mean),
        "D_std": np.full(s.size, 0.2),
        "V_mean": np.full(s.size, v_mean),
        "V_std": np.full(s.size, 2.0),
    }


def trace(rounds: int, d: float, v: float, spread: float, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    s = np.tile(np.arange(0.0, LENGTH_M, 2.5), rounds)
    r = np.repeat(np.arange(rounds), s.size // rounds)
    return {
        "station_in_lap": s,
        "D": d + spread * rng.standard_normal(s.size),
        "V": v + 5 * spread * rng.standard_normal(s.size),
        "round": r,
    }


def summary(bias: float, d_in: float, ratio: float) -> dict:
    return {
        "rounds_completed": 2,
        "collisions": 0,
        "D_in_band": d_in,
        "V_in_band": 0.5,
        "speed_bias_kmh": bias,
        "D_mae_m": 0.3,
        "V_mae_kmh": abs(bias),
        "steps": 480,
        "D_var_ratio_median": ratio,
        "V_var_ratio_median": ratio,
        "gp_comparison": {"D_mean_kl": 2 * ratio, "V_mean_kl": 3.0 / (1 + ratio)},
    }


def fake_results(
    profile: Profile = QUICK, seeds: tuple[int, ...] = (1, 2), with_fov: bool = False
) -> StudyResults:
    fields = ALL_FIELDS if with_fov else {"layout_pool"}
    plan = build_plan(profile.__class__(**{**profile.__dict__, "seeds": seeds}), fields | {"seed"})
    r = StudyResults(plan.profile.to_dict(), plan.to_dict(), "fake")
    r.human_band = band()
    r.expert_rounds = 8
    r.stage_seconds = {
        "demos": 10.0,
        "gp-fit": 2.0,
        "train": 30.0,
        "evaluate": 5.0,
        "generalize": 4.0,
    }
    for t in plan.runnable_trainings():
        r.trainings[t.id] = TrainingOutcome(t.id, f"/x/{t.id}.pt", 3072, 15.0)
    for e in plan.runnable_evaluations():
        det = e.training.startswith("deterministic")
        seed = int(e.training.rsplit("-s", 1)[1])
        bias = (6.0 if det else 4.0) + 0.5 * seed
        if e.training.startswith("fov-long"):
            bias -= 3.0
        ratio = 0.05 if det else 0.9
        out = EvalOutcome(
            e.id,
            e.training,
            e.mode,
            e.stage,
            e.track,
            e.layout,
            e.layout_seed,
            summary(bias, 0.93, ratio),
            1.0,
        )
        if e.stage == "evaluate":
            out.trace = trace(2, 3.0, 80.0 + bias, 0.02 if det else 0.2, seed)
            out.band = band()
        else:
            hits = [
                {
                    "index": k,
                    "station_m": 50.0 * k,
                    "track_position_m": 3.0,
                    "passed": not (k % 4 == 0 if det else k == 0),
                    "hit": (k % 4 == 0 if det else k == 0),
                    "curvature_1pm": 0.02 if k % 4 == 0 else 0.002,
                    "speed_kmh": 80.0,
                }
                for k in range(8)
            ]
            out.barricades = hits
            out.summary.update(
                {
                    "barricades_total": 8,
                    "barricades_passed": sum(b["passed"] for b in hits),
                    "barricades_hit": sum(b["hit"] for b in hits),
                    # the stochastic agent's drive ends at its hit: 2 more never reached
                    "barricades_missed": 0 if det else 2,
                    # the deterministic agent's drive ends off the road in a sharp bend
                    "attempts": [
                        {
                            "attempt": 0,
                            "reason": "off_road" if det else "collision",
                            "station_m": 390.0,
                            "curvature_1pm": -0.02 if det else 0.0,
                            "speed_kmh": 85.0,
                            "barricades_ahead": 0 if det else 2,
                        }
                    ],
                }
            )
        r.evaluations.append(out)
    return r
