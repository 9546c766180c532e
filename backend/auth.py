"""The admin token: made on first start in the data folder (or DRIVELAB_ADMIN_TOKEN).

There is no default secret. Clients send `Authorization: Bearer <token>`; the dashboard
signs in once and sends a session cookie instead (`backend/session.py`). The SSE endpoint
also takes `?token=` for scripts whose EventSource cannot set headers.
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path
from typing import Annotated

from fastapi import Depends, HTTPException, Query, Request, WebSocket, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from starlette.requests import HTTPConnection

from backend import session as browser_session
from backend.session import CSRF_HEADER, SESSION_COOKIE

TOKEN_FILE = "admin_token"
MIN_TOKEN_CHARS = 16


def load_or_create_token(data_dir: Path) -> tuple[str, bool]:
    """Returns (token, created). The file is readable by its owner only.

    (DRIVELAB_ADMIN_TOKEN, when set, is read by `Settings` and used instead.)"""
    path = data_dir / TOKEN_FILE
    if path.exists():
        token = path.read_text().strip()
        if len(token) >= MIN_TOKEN_CHARS:
            return token, False
    data_dir.mkdir(parents=True, exist_ok=True)
    token = secrets.token_urlsafe(32)
    # Create with 0600 from the start: never world-readable, not even for a moment.
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(token + "\n")
    return token, True


bearer = HTTPBearer(auto_error=False, description="the admin token")

# The checks are async on purpose: a sync dependency costs a trip through the thread pool
# on every request, and comparing two strings never blocks.


def _check(request: Request, supplied: str | None) -> None:
    expected: str = request.app.state.admin_token
    if not supplied or not secrets.compare_digest(supplied.encode(), expected.encode()):
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            detail="admin token required: send 'Authorization: Bearer <token>'",
            headers={"WWW-Authenticate": "Bearer"},
        )


# -- the browser session (cookie) ------------------------------------------------------
# A page never holds the token: it signs in once (`POST /api/session`) and then sends the
# HttpOnly session cookie. SameSite=Strict keeps other sites from sending it, and every
# mutating call must also echo the session's CSRF value in a header, which another site
# cannot read.

MUTATING_METHODS = frozenset({"POST", "PUT", "PATCH", "DELETE"})


def _auth_error(code: int, loc: list[str], msg: str, kind: str) -> HTTPException:
    return HTTPException(
        code,
        detail=[{"type": kind, "loc": loc, "msg": msg}],
        headers={"WWW-Authenticate": "Bearer"},
    )


def _check_cookie(conn: HTTPConnection, session_id: str, method: str) -> None:
    found = browser_session.lookup(conn.app.state.db, session_id)
    if found is None:
        raise _auth_error(
            401,
            ["cookie", SESSION_COOKIE],
            "session expired or signed out: sign in again",
            "session_expired",
        )
    if method in MUTATING_METHODS and not browser_session.csrf_matches(
        found, conn.headers.get(CSRF_HEADER)
    ):
        raise _auth_error(
            403,
            ["header", CSRF_HEADER.lower()],
            f"a signed-in browser must send the {CSRF_HEADER} header on {method}",
            "csrf_missing",
        )


async def require_admin(
    request: Request,
    creds: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer)],
) -> None:
    """The Bearer token, or a browser session cookie (with the CSRF header when mutating)."""
    session_id = request.cookies.get(SESSION_COOKIE)
    if creds is None and session_id:
        _check_cookie(request, session_id, request.method)
        return
    _check(request, creds.credentials if creds else None)


async def require_admin_or_query(
    request: Request,
    creds: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer)],
    token: Annotated[str | None, Query(max_length=256, description="for EventSource")] = None,
) -> None:
    session_id = request.cookies.get(SESSION_COOKIE)
    if creds is None and token is None and session_id:
        _check_cookie(request, session_id, request.method)
        return
    _check(request, creds.credentials if creds else token)


def websocket_allowed(websocket: WebSocket) -> bool:
    """For a WebSocket route: the Bearer token or a live session cookie, from this origin.

    Browsers send cookies on a cross-site WebSocket handshake under some rules, and a
    handshake carries no CSRF header, so a cookie counts only when the Origin is this host.
    """
    auth = websocket.headers.get("authorization", "")
    if auth.lower().startswith("bearer "):
        expected: str = websocket.app.state.admin_token
        return secrets.compare_digest(auth[7:].strip().encode(), expected.encode())
    session_id = websocket.cookies.get(SESSION_COOKIE)
    if not session_id:
        return False
    origin = websocket.headers.get("origin")
    host = websocket.headers.get("host")
    if origin is None or host is None or origin.split("://", 1)[-1] != host:
        return False
    return browser_session.lookup(websocket.app.state.db, session_id) is not None
