"""Service settings, from the environment (and `drivelab serve` options)."""

from __future__ import annotations

import os
from dataclasses import dataclass, field

from db.engine import default_url

MiB = 1024 * 1024


def _origins() -> list[str]:
    raw = os.environ.get("DRIVELAB_CORS_ORIGINS", "")
    return [o.strip() for o in raw.split(",") if o.strip()]


@dataclass
class Settings:
    db_url: str = field(default_factory=default_url)
    # None: read DRIVELAB_ADMIN_TOKEN, else the token file in the data folder (made once).
    admin_token: str | None = None
    # Closed by default: no cross-origin browser access unless origins are listed.
    cors_origins: list[str] = field(default_factory=_origins)
    max_body_bytes: int = field(
        default_factory=lambda: int(os.environ.get("DRIVELAB_MAX_UPLOAD_BYTES", 32 * MiB))
    )
    sse_poll_s: float = 0.2
    # Open SSE streams end on their own at shutdown so Ctrl-C is quick.
    sse_keepalive_s: float = 15.0
    migrate: bool = True
    # Encoded answers of the hot reads kept in memory (`backend/response_cache.py`); 0 keeps
    # and shares none, so every request reads and encodes (the benchmark's baseline).
    response_cache_entries: int = 256
    # The viser 3D view's port (`drivelab serve --scene-port`); None: no scene server runs.
    scene_port: int | None = None
