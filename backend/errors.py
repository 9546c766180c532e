"""Domain errors to HTTP: unknown ids 404, state conflicts 409, bad fields 422."""

from __future__ import annotations

from typing import Any

from fastapi import FastAPI, HTTPException, Request
from fastapi.responses import JSONResponse
from pydantic import ValidationError
from sqlalchemy.exc import IntegrityError

from db.queue import JobStateError


def not_found(what: str, key: Any) -> HTTPException:
    return HTTPException(404, detail=f"{what} {key} not found")


def conflict(message: str) -> HTTPException:
    return HTTPException(409, detail=message)


def field_error(loc: list[str | int], message: str, value: Any = None) -> HTTPException:
    """422 in FastAPI's own shape, naming the field."""
    return HTTPException(
        422, detail=[{"type": "value_error", "loc": loc, "msg": message, "input": value}]
    )


def validation_error(prefix: list[str | int], exc: ValidationError) -> HTTPException:
    errors = [
        {
            "type": e["type"],
            "loc": [*prefix, *e["loc"]],
            "msg": e["msg"],
            "input": e.get("input"),
        }
        for e in exc.errors(include_url=False, include_context=False)
    ]
    return HTTPException(422, detail=errors)


def install(app: FastAPI) -> None:
    @app.exception_handler(JobStateError)
    async def _state(_req: Request, exc: JobStateError) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=409)

    @app.exception_handler(LookupError)
    async def _missing(_req: Request, exc: LookupError) -> JSONResponse:
        return JSONResponse({"detail": str(exc).strip("'\"")}, status_code=404)

    @app.exception_handler(IntegrityError)
    async def _integrity(_req: Request, exc: IntegrityError) -> JSONResponse:
        # A unique name taken, or a reference to a row that is gone; nothing was written.
        return JSONResponse({"detail": f"conflict: {exc.orig}"}, status_code=409)
