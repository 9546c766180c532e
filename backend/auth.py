"""The admin token: made on first start in the data folder (or DRIVELAB_ADMIN_TOKEN).

There is no default secret. Clients send `Authorization: Bearer <token>`; a browser's
EventSource cannot set headers, so the SSE endpoint also takes `?token=`.
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path
from typing import Annotated

from fastapi import Depends, HTTPException, Query, Request, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

TOKEN_FILE = "admin_token"
MIN_TOKEN_CHARS = 16


def load_or_create_token(data_dir: Path) -> tuple[str, bool]:
    """Returns (token, created). The file is readable by its owner only."""
    env = os.environ.get("DRIVELAB_ADMIN_TOKEN")
    if env:
        if len(env) < MIN_TOKEN_CHARS:
            raise ValueError(
                f"DRIVELAB_ADMIN_TOKEN is too short; use at least {MIN_TOKEN_CHARS} characters"
            )
        return env, False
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


async def require_admin(
    request: Request,
    creds: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer)],
) -> None:
    _check(request, creds.credentials if creds else None)


async def require_admin_or_query(
    request: Request,
    creds: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer)],
    token: Annotated[str | None, Query(max_length=256, description="for EventSource")] = None,
) -> None:
    _check(request, creds.credentials if creds else token)


AdminDep = Depends(require_admin)
