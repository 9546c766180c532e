"""How long another profile would take, scaled from the rates a run measured: an estimate,
labelled so everywhere it is shown.

Rates (from `StudyResults.stage_seconds` and the outcomes): the demos' seconds per
participant round, the GP fit's seconds per expert round, training env steps per second,
evaluation seconds per driven step. A round of the paper's road is ~1,950 steps at the
expert's ~87 km/h (4.7 km); one of gen314 ~1,300.
"""

from __future__ import annotations

from typing import Any

from workers.reproduce.plan import Plan
from workers.reproduce.results import StudyResults

STEPS_PER_ROUND = {"paper": 1950, "gen314": 1300}  # 10 Hz at the expert's mean speed
GEN_LENGTH_RATIO = 3.14 / 4.7  # gen314's length over the paper road's
SCORECARD_REFERENCES_S = 940.0  # README "Measures and the scorecard": 882-940 s, once


def rates(r: StudyResults) -> dict[str, float | None]:
    p = r.profile
    demo_rounds = p["demo_participants"] * (p["demo_rounds"] + p["demo_practice_rounds"])
    train_steps = sum(t.steps for t in r.trainings.values() if t.error is None)
    train_s = sum(t.seconds for t in r.trainings.values() if t.error is None)
    eval_steps = sum(int(e.summary.get("steps") or 0) for e in r.evaluations if not e.error)
    eval_s = sum(e.seconds for e in r.evaluations if not e.error)
    fit_s = r.stage_seconds.get("gp-fit")
    return {
        "demo_s_per_round": (r.stage_seconds["demos"] / demo_rounds)
        if "demos" in r.stage_seconds
        else None,
        "fit_s_per_expert_round": (fit_s / max(r.expert_rounds, 1)) if fit_s is not None else None,
        "train_steps_per_s": (train_steps / train_s) if train_s > 0 else None,
        "eval_s_per_step": (eval_s / eval_steps) if eval_steps > 0 else None,
    }


def estimate(r: StudyResults, target: Plan) -> dict[str, Any]:
    """Seconds per stage of `target` at the rates of `r` (None where a rate is missing)."""
    rt = rates(r)
    p = target.profile
    out: dict[str, float | None] = {}
    out["demos"] = _mul(
        rt["demo_s_per_round"], p.demo_participants * (p.demo_rounds + p.demo_practice_rounds)
    )
    out["gp-fit"] = _mul(rt["fit_s_per_expert_round"], p.demo_rounds)
    steps = len(target.runnable_trainings()) * p.total_steps
    out["train"] = (steps / rt["train_steps_per_s"]) if rt["train_steps_per_s"] else None
    ev = target.runnable_evaluations("evaluate")
    out["evaluate"] = _mul(
        rt["eval_s_per_step"], sum(e.rounds * STEPS_PER_ROUND["paper"] for e in ev)
    )
    if out["evaluate"] is not None and p.scorecard:
        out["evaluate"] += SCORECARD_REFERENCES_S
    gen = target.runnable_evaluations("generalize")
    drive = _mul(
        rt["eval_s_per_step"],
        sum(e.rounds * STEPS_PER_ROUND.get(e.track or "paper", 1950) for e in gen),
    )
    # With the human band there, the expert (one participant, workers.pipeline.road_expert)
    # drives each new road once: a session of its rounds at the road's length.
    roads = len(p.gen_layouts) * len(p.gen_layout_seeds) if p.gen_human_band else 0
    rounds = p.demo_rounds + p.demo_practice_rounds
    expert = _mul(rt["demo_s_per_round"], roads * rounds * GEN_LENGTH_RATIO)
    out["generalize"] = (drive or 0.0) + (expert or 0.0) if drive is not None else None
    known = [v for v in out.values() if v is not None]
    return {
        "label": "estimate (not a measured run)",
        "from_profile": r.profile["name"],
        "rates": rt,
        "stages_s": out,
        "total_s": sum(known) if len(known) == len(out) else None,
        "trainings": len(target.runnable_trainings()),
        "training_steps": steps,
    }


def _mul(a: float | None, b: float) -> float | None:
    return None if a is None else a * b
