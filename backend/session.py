"""Browser sessions (the dashboard's sign-in), HTTP-free.

The browser trades the admin token once for a random session id in an HttpOnly cookie; the
database keeps only the id's SHA-256 and the session's CSRF value, so every API process knows
every session and a copy of the database signs no one in. Lookups are cached in the process
for a few seconds: a sign-out is immediate in the process that served it and reaches the
others within `CACHE_S`.
"""

from __future__ import annotations

import hashlib
import secrets
import threading
import time
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta

from sqlalchemy import delete

from db.engine import Database
from db.models import BrowserSession

SESSION_COOKIE = "drivelab_session"
CSRF_COOKIE = "drivelab_csrf"
CSRF_HEADER = "X-CSRF-Token"
LIFETIME_S = 24 * 3600
CACHE_S = 5.0
CACHE_MAX_ENTRIES = 1024


@dataclass(frozen=True)
class Found:
    csrf: str
    expires_at: datetime


@dataclass(frozen=True)
class Created:
    session_id: str
    csrf: str
    expires_at: datetime


def _hash(session_id: str) -> str:
    return hashlib.sha256(session_id.encode()).hexdigest()


_lock = threading.Lock()
# id hash -> (what the database said, when it said it on the monotonic clock)
_cache: dict[str, tuple[Found | None, float]] = {}


def _remember(key: str, found: Found | None) -> None:
    with _lock:
        if len(_cache) >= CACHE_MAX_ENTRIES:
            _cache.clear()
        _cache[key] = (found, time.monotonic())


def create(db: Database, lifetime_s: int = LIFETIME_S) -> Created:
    """A new session; expired ones are deleted on the way."""
    session_id = secrets.token_urlsafe(32)
    csrf = secrets.token_urlsafe(32)
    now = datetime.now(UTC)
    expires_at = now + timedelta(seconds=lifetime_s)
    with db.write() as s:
        s.execute(delete(BrowserSession).where(BrowserSession.expires_at < now))
        s.add(BrowserSession(id_hash=_hash(session_id), csrf=csrf, expires_at=expires_at))
    _remember(_hash(session_id), Found(csrf, expires_at))
    return Created(session_id, csrf, expires_at)


def lookup(db: Database, session_id: str | None) -> Found | None:
    """The live session of this cookie value, or None."""
    if not session_id or len(session_id) > 256:
        return None
    key = _hash(session_id)
    with _lock:
        hit = _cache.get(key)
    if hit is not None and time.monotonic() - hit[1] < CACHE_S:
        found = hit[0]
    else:
        with db.read() as s:
            row = s.get(BrowserSession, key)
            found = None if row is None else Found(row.csrf, row.expires_at)
        _remember(key, found)
    if found is None or found.expires_at <= datetime.now(UTC):
        return None
    return found


def end(db: Database, session_id: str | None) -> None:
    if not session_id or len(session_id) > 256:
        return
    key = _hash(session_id)
    with db.write() as s:
        s.execute(delete(BrowserSession).where(BrowserSession.id_hash == key))
    _remember(key, None)


def csrf_matches(found: Found, supplied: str | None) -> bool:
    return bool(supplied) and secrets.compare_digest(str(supplied).encode(), found.csrf.encode())
