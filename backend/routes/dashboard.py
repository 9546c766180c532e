"""Reads the dashboard needs and the rest of the API does not give: the fields of its forms,
and the newest numbers of many runs at once (the overview's table).

A page builds its forms from `GET /api/forms` (the models the API validates with), so a new
training option shows up in the browser without touching the page, and the API's own 422
stays the one place that checks values.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Annotated, Any

from fastapi import APIRouter, Query
from pydantic import BaseModel
from sqlalchemy import select

from backend.deps import SessionDep
from backend.errors import field_error
from backend.schemas import MAX_ID, EvaluationIn, RunIn
from db.models import Evaluation, MetricPoint
from workers.jobs.params import DemosParams, GPFitParams, RunConfig, training_option_fields

router = APIRouter(tags=["dashboard"])

SUMMARY_METRICS = ("charts/episodic_return", "charts/rounds_completed", "charts/SPS")
MAX_SUMMARY_RUNS = 200

KEYS = ("default", "minimum", "maximum", "exclusiveMinimum", "minLength", "maxLength", "pattern")


def _field(name: str, spec: dict[str, Any], required: bool) -> dict[str, Any]:
    options = spec.get("anyOf", [spec])
    kinds = [o.get("type") for o in options if o.get("type") not in (None, "null")]
    nullable = any(o.get("type") == "null" for o in options)
    out: dict[str, Any] = {
        "name": name,
        "type": kinds[0] if kinds else "string",
        "nullable": nullable,
        "required": required,
        "description": spec.get("description", ""),
    }
    for key in KEYS:
        for o in (spec, *options):
            if key in o:
                out[key] = o[key]
                break
    enum = next((o["enum"] for o in (spec, *options) if "enum" in o), None)
    if enum is None:
        enum = next((o["const"] for o in options if "const" in o), None)
        enum = [enum] if enum is not None else None
    if enum is not None:
        out["enum"] = enum
    return out


def _fields(model: type[BaseModel], skip: tuple[str, ...] = ()) -> list[dict[str, Any]]:
    schema = model.model_json_schema()
    required = set(schema.get("required", []))
    return [
        _field(name, spec, name in required)
        for name, spec in schema["properties"].items()
        if name not in skip and spec.get("type") != "object" and "$ref" not in spec
    ]


def _training_options() -> list[dict[str, Any]]:
    """The learner's other settings (`TrainConfig`), settable as a run's `overrides`."""
    own = set(RunConfig.model_fields) | {"seed"}
    out = []
    for f in training_option_fields():
        if f.name in own or f.default is dataclasses.MISSING:
            continue  # set in the form itself, or a nested block (reward) set as JSON
        value = f.default
        if value is not None and not isinstance(value, bool | int | float | str):
            continue
        declared = str(f.type)
        kind = next(
            (
                k
                for t, k in (
                    ("list[", "list"),  # of names, typed comma-separated
                    ("bool", "boolean"),
                    ("int", "integer"),
                    ("float", "number"),
                    ("str", "string"),
                )
                if t in declared
            ),
            "string",
        )
        out.append({"name": f.name, "type": kind, "nullable": value is None, "default": value})
    return out


@functools.cache
def _forms() -> dict[str, Any]:
    return {
        "run": {
            "post": "/api/experiments/{experiment_id}/runs",
            "fields": _fields(RunIn, skip=("config",)),
            "config": _fields(RunConfig, skip=("overrides",)),
            "overrides": _training_options(),
        },
        "demos": {"post": "/api/jobs", "kind": "demos", "fields": _fields(DemosParams)},
        "gp-fit": {"post": "/api/gp-fits", "fields": _fields(GPFitParams)},
        "evaluation": {
            "post": "/api/runs/{run_id}/evaluations",
            "fields": _fields(EvaluationIn),
        },
    }


@router.get("/forms")
def forms() -> dict[str, Any]:
    """Per form: where it posts, and its fields (type, default, bounds, choices, help)."""
    return _forms()


class RunSummary(BaseModel):
    run_id: int
    newest: dict[str, dict[str, float]]  # metric name -> {"step", "value"}
    evaluation: dict[str, Any] | None  # the newest evaluation's numbers


@router.get("/run-summaries", response_model=list[RunSummary])
def run_summaries(
    session: SessionDep,
    ids: Annotated[str, Query(max_length=4000, description="comma-separated run ids")],
) -> list[RunSummary]:
    """Per run: the newest value of the headline metrics, and the numbers of its newest
    finished evaluation."""
    try:
        run_ids = sorted({int(i) for i in ids.split(",") if i.strip()})
    except ValueError:
        raise field_error(["query", "ids"], "comma-separated run ids", ids) from None
    if len(run_ids) > MAX_SUMMARY_RUNS or any(not 1 <= i <= MAX_ID for i in run_ids):
        raise field_error(["query", "ids"], f"1 to {MAX_SUMMARY_RUNS} run ids, each >= 1", ids)
    out = []
    for run_id in run_ids:
        newest: dict[str, dict[str, float]] = {}
        for name in SUMMARY_METRICS:
            row = session.execute(
                select(MetricPoint.step, MetricPoint.value)
                .where(MetricPoint.run_id == run_id, MetricPoint.name == name)
                .order_by(MetricPoint.step.desc())
                .limit(1)
            ).first()
            if row is not None:
                newest[name] = {"step": row.step, "value": row.value}
        ev = session.scalars(
            select(Evaluation)
            .where(Evaluation.run_id == run_id, Evaluation.status == "succeeded")
            .order_by(Evaluation.id.desc())
            .limit(1)
        ).first()
        evaluation = None
        if ev is not None:
            band = (ev.similarity or {}).get("band", {})
            evaluation = {
                "id": ev.id,
                "rounds": ev.rounds,
                "completed": ev.completed,
                "collisions": ev.collisions,
                "D_in_band": band.get("D_in_band"),
                "V_in_band": band.get("V_in_band"),
            }
        out.append(RunSummary(run_id=run_id, newest=newest, evaluation=evaluation))
    return out
