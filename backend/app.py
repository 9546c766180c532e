"""The FastAPI application: `create_app(settings)`; `drivelab serve` runs it with uvicorn.

Routes live in `backend/routes/` (thin: validate, call db/crud, shape the answer). The API
process never imports torch: jobs that need it run in the workers.
"""

from __future__ import annotations

import threading
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import Depends, FastAPI
from fastapi.middleware.cors import CORSMiddleware
from fastapi.staticfiles import StaticFiles

from backend import errors
from backend.auth import load_or_create_token, require_admin
from backend.response_cache import VersionedCache
from backend.routes import drives, events, experiments_runs, gp, health, jobs, tracks
from backend.settings import Settings
from db import open_database

API_PREFIX = "/api"
WEB_DIR = Path(__file__).resolve().parents[1] / "web"


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()
    db = open_database(settings.db_url, migrate=settings.migrate)
    if settings.admin_token is not None:
        token, created = settings.admin_token, False
    else:
        token, created = load_or_create_token(db.data_dir)

    @asynccontextmanager
    async def lifespan(_app: FastAPI) -> AsyncIterator[None]:
        yield
        app.state.stopping.set()
        db.dispose()

    app = FastAPI(
        title="drivelab",
        summary="Human-like driving policies: demos, GP fits, PPO trainings, evaluations.",
        version="0.1.0",
        lifespan=lifespan,
        max_body_size=settings.max_body_bytes,
    )
    app.state.db = db
    app.state.settings = settings
    app.state.admin_token = token
    app.state.token_created = created
    app.state.stopping = threading.Event()
    app.state.response_cache = VersionedCache(max_entries=settings.response_cache_entries)

    if settings.cors_origins:
        app.add_middleware(
            CORSMiddleware,
            allow_origins=settings.cors_origins,
            allow_methods=["GET", "POST", "DELETE"],
            allow_headers=["Authorization", "Content-Type", "Last-Event-ID"],
        )
    errors.install(app)

    app.include_router(health.router, prefix=API_PREFIX)
    app.include_router(events.router, prefix=API_PREFIX)  # its own auth (token in the query)
    # The dashboard's polled reads first: routes are matched in order. Each module is
    # included straight into the app: through one shared protected router, FastAPI's path
    # matching and dependency solving made an in-process call of /api/runs take 541 µs
    # instead of 210 (a one-off profile).
    for module in (experiments_runs, jobs, drives, gp, tracks):
        app.include_router(module.router, prefix=API_PREFIX, dependencies=[Depends(require_admin)])
    if WEB_DIR.is_dir():
        # The browser pages (no secrets in them; every API call they make needs the token).
        app.mount("/", StaticFiles(directory=WEB_DIR, html=True), name="web")
    return app
