"""The OpenAPI schema, completed: every status a route can answer, with the one error body.

Routes declare their own particular statuses (a 409, a 415) with `errors.responses`; the
ones that follow from a route's shape are added here, so no route can forget them: 404 where
a path names something, 422 where there is any input, 413 where there is a body. FastAPI's
own 422 schema (`HTTPValidationError`) is replaced by the error body every answer uses.
"""

from __future__ import annotations

from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi

from backend.errors import _DESCRIPTIONS
from backend.schemas import ErrorBody

_REF = "#/components/schemas/ErrorBody"
_METHODS = ("get", "post", "put", "patch", "delete")


def _error_response(code: int) -> dict[str, Any]:
    return {
        "description": _DESCRIPTIONS[code],
        "content": {"application/json": {"schema": {"$ref": _REF}}},
    }


def _names() -> dict[str, list[str]]:
    from workers.sim import LAYOUTS, TRACKS

    return {"track": sorted(TRACKS), "layout": sorted(LAYOUTS)}


def _enum(spec: dict[str, Any], values: list[str]) -> None:
    """A string field (or a nullable one) becomes a choice of `values`."""
    for option in spec.get("anyOf", [spec]):
        if option.get("type") == "string":
            option["enum"] = values


def _name_enums(schema: dict[str, Any]) -> None:
    # Validated against the simulator's own lists (workers.jobs.params); named here so a
    # client sees the choices. Read when the schema is first asked for, not at import.
    names = _names()
    for comp in schema.get("components", {}).get("schemas", {}).values():
        for field, spec in comp.get("properties", {}).items():
            if field in names:
                _enum(spec, names[field])
    for path, item in schema.get("paths", {}).items():
        for method in _METHODS:
            for param in (item.get(method) or {}).get("parameters", []):
                field = param["name"]
                if path.startswith("/api/tracks/{name}") and field == "name":
                    field = "track"
                if field in names and "schema" in param:
                    _enum(param["schema"], names[field])


def complete(schema: dict[str, Any]) -> dict[str, Any]:
    _name_enums(schema)
    for item in schema.get("paths", {}).values():
        for method in _METHODS:
            op = item.get(method)
            if op is None:
                continue
            params = op.get("parameters", [])
            out = op.setdefault("responses", {})
            if any(p.get("in") == "path" for p in params):
                out.setdefault("404", _error_response(404))
            if params or "requestBody" in op:
                out["422"] = _error_response(422)
            if "requestBody" in op:
                out.setdefault("413", _error_response(413))
    comps = schema.setdefault("components", {}).setdefault("schemas", {})
    for name in ("HTTPValidationError", "ValidationError"):
        comps.pop(name, None)
    if "ErrorBody" not in comps:
        comps["ErrorBody"] = ErrorBody.model_json_schema(
            ref_template="#/components/schemas/{model}"
        )
        for name, sub in comps["ErrorBody"].pop("$defs", {}).items():
            comps.setdefault(name, sub)
    return schema


def install(app: FastAPI) -> None:
    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            app.openapi_schema = complete(
                get_openapi(
                    title=app.title,
                    version=app.version,
                    summary=app.summary,
                    routes=app.routes,
                )
            )
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
