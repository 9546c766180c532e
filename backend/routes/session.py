"""The browser session: trade the admin token once for an HttpOnly cookie, and sign out.

The token is sent in the body of one POST and never again; the page then holds only the CSRF
value (also in the readable `drivelab_csrf` cookie), which it echoes in `X-CSRF-Token` on
every mutating call (`backend.auth.require_admin`).
"""

from __future__ import annotations

import secrets
from datetime import datetime

from fastapi import APIRouter, HTTPException, Request, Response
from pydantic import BaseModel, Field

from backend import session as browser_session
from backend.schemas import In
from backend.session import CSRF_COOKIE, CSRF_HEADER, LIFETIME_S, SESSION_COOKIE

router = APIRouter(tags=["session"])

NO_STORE = {"Cache-Control": "no-store"}


class SessionIn(In):
    token: str = Field(min_length=1, max_length=256, description="the admin token")


class SessionOut(BaseModel):
    csrf: str = Field(description=f"send it as {CSRF_HEADER} on POST, PUT, PATCH and DELETE")
    expires_at: datetime


def _error(code: int, loc: list[str], msg: str, kind: str) -> HTTPException:
    return HTTPException(code, detail=[{"type": kind, "loc": loc, "msg": msg}], headers=NO_STORE)


def _set_cookies(request: Request, response: Response, session_id: str, csrf: str) -> None:
    secure = request.url.scheme == "https"
    common = {"max_age": LIFETIME_S, "path": "/", "samesite": "strict", "secure": secure}
    response.set_cookie(SESSION_COOKIE, session_id, httponly=True, **common)  # type: ignore[arg-type]
    # Readable by the page's script on purpose: it is the double-submit CSRF value.
    response.set_cookie(CSRF_COOKIE, csrf, httponly=False, **common)  # type: ignore[arg-type]


@router.post("/session", response_model=SessionOut, responses={401: {}})
def sign_in(request: Request, response: Response, body: SessionIn) -> SessionOut:
    """Sign a browser in with the admin token; sets the session and CSRF cookies."""
    expected: str = request.app.state.admin_token
    if not secrets.compare_digest(body.token.encode(), expected.encode()):
        raise _error(401, ["body", "token"], "wrong admin token", "wrong_token")
    created = browser_session.create(request.app.state.db)
    _set_cookies(request, response, created.session_id, created.csrf)
    response.headers.update(NO_STORE)
    return SessionOut(csrf=created.csrf, expires_at=created.expires_at)


@router.get("/session", response_model=SessionOut, responses={401: {}})
def current(request: Request, response: Response) -> SessionOut:
    """The signed-in browser's session (401 without one): how a page knows it may stay."""
    found = browser_session.lookup(request.app.state.db, request.cookies.get(SESSION_COOKIE))
    if found is None:
        raise _error(401, ["cookie", SESSION_COOKIE], "not signed in", "no_session")
    response.headers.update(NO_STORE)
    return SessionOut(csrf=found.csrf, expires_at=found.expires_at)


@router.delete("/session", status_code=204, responses={403: {}})
def sign_out(request: Request) -> Response:
    """End the session (needs the CSRF header while it is live) and clear both cookies."""
    db = request.app.state.db
    session_id = request.cookies.get(SESSION_COOKIE)
    found = browser_session.lookup(db, session_id)
    if found is not None and not browser_session.csrf_matches(
        found, request.headers.get(CSRF_HEADER)
    ):
        raise _error(
            403, ["header", CSRF_HEADER.lower()], f"send the {CSRF_HEADER} header", "csrf_missing"
        )
    browser_session.end(db, session_id)
    response = Response(status_code=204, headers=NO_STORE)
    for name in (SESSION_COOKIE, CSRF_COOKIE):
        response.delete_cookie(name, path="/", samesite="strict")
    return response
