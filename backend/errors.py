"""Errors to HTTP, in one shape everywhere: FastAPI's 422 list.

`{"detail": [{"type": "...", "loc": [...], "msg": "...", "input"?: ...}]}` for every error
answer (401, 403, 404, 409, 413, 422): a page shows `msg` beside the field named by the
last string of `loc`. Domain errors (`backend/exceptions.py`) carry their own status;
`responses(...)` documents the statuses of a route with this shape in the OpenAPI schema.
"""

from __future__ import annotations

from http import HTTPStatus
from typing import Any

from fastapi import FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import ValidationError
from sqlalchemy.exc import IntegrityError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from backend.exceptions import Conflict, DomainError, Invalid, Loc, NotFound
from backend.schemas import ErrorBody
from db.queue import JobStateError

# The `type` of an error that only has a status (Starlette's own 404, 405, 413, ...).
_TYPES = {
    401: "unauthorized",
    403: "forbidden",
    404: "not_found",
    405: "method_not_allowed",
    409: "conflict",
    413: "content_too_large",
    415: "unsupported_media_type",
    422: "value_error",
}


def not_found(what: str, key: Any, loc: Loc | None = None) -> NotFound:
    return NotFound(what, key, loc)


def conflict(message: str, loc: Loc | None = None) -> Conflict:
    return Conflict(message, loc)


def field_error(loc: Loc, message: str, value: Any = None) -> Invalid:
    """422 naming the field."""
    return Invalid(message, loc, value)


def validation_error(prefix: Loc, exc: ValidationError) -> Invalid:
    return Invalid.from_validation(prefix, exc)


def body(items: list[dict[str, Any]]) -> dict[str, Any]:
    return {"detail": jsonable_encoder(items)}


def answer(status: int, items: list[dict[str, Any]], headers: Any = None) -> JSONResponse:
    return JSONResponse(body(items), status_code=status, headers=headers)


def _items(status: int, detail: Any) -> list[dict[str, Any]]:
    if isinstance(detail, list) and all(isinstance(d, dict) for d in detail):
        return detail
    msg = detail if isinstance(detail, str) and detail else HTTPStatus(status).phrase
    return [{"type": _TYPES.get(status, "error"), "loc": [], "msg": msg}]


def _validation_items(errors: Any) -> list[dict[str, Any]]:
    out = []
    for e in errors:
        loc = list(e.get("loc", []))
        tag = (e.get("ctx") or {}).get("discriminator")
        if e.get("type") in ("union_tag_invalid", "union_tag_not_found") and tag:
            loc.append(str(tag).strip("'"))  # the field that picks the schema: name it
        msg = str(e["msg"]).removeprefix("Value error, ")  # pydantic's prefix of our own
        item = {"type": e.get("type", "value_error"), "loc": loc, "msg": msg}
        if "input" in e:
            item["input"] = e["input"]
        out.append(item)
    return out


_DESCRIPTIONS = {
    401: "no admin token, or a wrong one (or no browser session)",
    403: "a signed-in browser sent no CSRF header on a change",
    404: "no such thing",
    409: "the change conflicts with the current state",
    413: "the request body is over the size limit",
    415: "the body is not of a type this route takes",
    422: "a field is invalid (the list names each one)",
}


def responses(*codes: int) -> dict[int | str, dict[str, Any]]:
    """The OpenAPI `responses` of error statuses, each with the one error body."""
    return {c: {"model": ErrorBody, "description": _DESCRIPTIONS[c]} for c in codes}


class BodyLimit:
    """Refuses a body over `max_bytes` with a 413 of the error shape: at once when its
    Content-Length says so, else as soon as the bytes read pass the limit."""

    def __init__(self, app: ASGIApp, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        for name, value in scope.get("headers", ()):
            if name == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    declared = 0
                if declared > self.max_bytes:
                    await self._refuse(scope, receive, send)
                    return
        seen = 0

        async def limited() -> Message:
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > self.max_bytes:
                    raise StarletteHTTPException(413, self._msg())
            return message

        await self.app(scope, limited, send)

    def _msg(self) -> str:
        return f"the request body is over the limit of {self.max_bytes} bytes"

    async def _refuse(self, scope: Scope, receive: Receive, send: Send) -> None:
        items = [{"type": _TYPES[413], "loc": ["body"], "msg": self._msg()}]
        await answer(413, items, {"Connection": "close"})(scope, receive, send)


def install(app: FastAPI) -> None:
    @app.exception_handler(DomainError)
    async def _domain(_req: Request, exc: DomainError) -> JSONResponse:
        return answer(exc.status, exc.items())

    @app.exception_handler(JobStateError)
    async def _state(_req: Request, exc: JobStateError) -> JSONResponse:
        return answer(409, [{"type": "conflict", "loc": [], "msg": str(exc)}])

    @app.exception_handler(LookupError)
    async def _missing(_req: Request, exc: LookupError) -> JSONResponse:
        return answer(404, [{"type": "not_found", "loc": [], "msg": str(exc).strip("'\"")}])

    @app.exception_handler(IntegrityError)
    async def _integrity(_req: Request, exc: IntegrityError) -> JSONResponse:
        # A unique name taken, or a reference to a row that is gone; nothing was written.
        return answer(409, [{"type": "conflict", "loc": [], "msg": f"conflict: {exc.orig}"}])

    @app.exception_handler(StarletteHTTPException)
    async def _http(_req: Request, exc: StarletteHTTPException) -> JSONResponse:
        if exc.status_code == 400:
            # FastAPI's "error parsing the body" (bytes that are not the declared type):
            # bad input like any other, so the one status for it.
            msg = exc.detail if isinstance(exc.detail, str) else "the body cannot be read"
            return answer(422, [{"type": "body_invalid", "loc": ["body"], "msg": msg}])
        return answer(exc.status_code, _items(exc.status_code, exc.detail), exc.headers)

    @app.exception_handler(RequestValidationError)
    async def _invalid(_req: Request, exc: RequestValidationError) -> JSONResponse:
        return answer(422, _validation_items(exc.errors()))
