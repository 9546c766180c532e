"""The FastAPI application: `create_app(settings)`; `drivelab serve` runs it with uvicorn.

Routes live in `backend/routes/` (thin: validate, call db/crud, shape the answer). The API
process never imports torch: jobs that need it run in the workers.
"""

from __future__ import annotations

import threading
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import Depends, FastAPI
from fastapi.middleware.cors import CORSMiddleware

from backend import errors, openapi, static
from backend.auth import MIN_TOKEN_CHARS, load_or_create_token, require_admin
from backend.response_cache import VersionedCache
from backend.routes import dashboard, drives, events, experiments_runs, gp, health, jobs, tracks
from backend.routes import drive as drive_routes
from backend.routes import reports as report_routes
from backend.routes import scene as scene_routes
from backend.routes import session as session_routes
from backend.routes import studies as study_routes
from backend.routes import vote as vote_routes
from backend.settings import Settings
from backend.static import WEB_DIR  # noqa: F401  (tests and tools find the pages here)
from db import open_database, revisions
from workers.errors import UserError

API_PREFIX = "/api"


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()
    db = open_database(settings.db_url, migrate=settings.migrate)
    if settings.admin_token is not None:
        if len(settings.admin_token) < MIN_TOKEN_CHARS:
            raise UserError(
                f"DRIVELAB_ADMIN_TOKEN is too short; use at least {MIN_TOKEN_CHARS} characters"
            )
        token, created = settings.admin_token, False
    else:
        token, created = load_or_create_token(db.data_dir)

    @asynccontextmanager
    async def lifespan(_app: FastAPI) -> AsyncIterator[None]:
        yield
        app.state.stopping.set()
        votes = getattr(app.state, "vote_store", None)
        if votes is not None:
            votes.close()
        db.dispose()

    app = FastAPI(
        title="drivelab",
        summary="Human-like driving policies: demos, GP fits, PPO trainings, evaluations.",
        version="0.1.0",
        lifespan=lifespan,
    )
    app.state.db = db
    app.state.settings = settings
    app.state.admin_token = token
    app.state.token_created = created
    app.state.stopping = threading.Event()
    app.state.response_cache = VersionedCache(
        max_entries=settings.response_cache_entries, salt=revisions.database_id(db)
    )

    if settings.cors_origins:
        app.add_middleware(
            CORSMiddleware,
            allow_origins=settings.cors_origins,
            allow_methods=["GET", "POST", "DELETE"],
            allow_headers=["Authorization", "Content-Type", "Last-Event-ID"],
        )
    # Our own limit, not FastAPI's max_body_size: its refusal of an announced length is plain text.
    app.add_middleware(errors.BodyLimit, max_bytes=settings.max_body_bytes)
    errors.install(app)
    openapi.install(app)

    app.include_router(health.router, prefix=API_PREFIX)
    app.include_router(events.router, prefix=API_PREFIX)  # its own auth (token in the query)
    app.include_router(session_routes.router, prefix=API_PREFIX)  # sign-in: the token itself
    # The dashboard's polled reads first: routes are matched in order. Each module is
    # included straight into the app: through one shared protected router, FastAPI's path
    # matching and dependency solving took over twice as long (README, "Service").
    for module in (experiments_runs, jobs, drives, gp, tracks, dashboard):
        app.include_router(
            module.router,
            prefix=API_PREFIX,
            dependencies=[Depends(require_admin)],
            responses=errors.responses(401, 403),
        )
    for module in (drive_routes, scene_routes):  # the drive page and the 3D view
        app.include_router(
            module.router,
            prefix=API_PREFIX,
            dependencies=[Depends(require_admin)],
            responses=errors.responses(401, 403),
        )
    app.include_router(drive_routes.ws_router)  # /ws/drive: checks its own auth
    app.include_router(
        study_routes.router,
        prefix=API_PREFIX,
        dependencies=[Depends(require_admin)],
        responses=errors.responses(401, 403),
    )
    # The public voting page and its API: no token, its own cookie; mounted at /vote ahead
    # of every route above, so voters do not pay for matching them (backend/routes/vote.py).
    vote_routes.install(app)
    app.include_router(
        report_routes.router,
        dependencies=[Depends(require_admin)],
        responses=errors.responses(401, 403),
    )  # drivelab reproduce
    # The dashboard's pages and libraries: keep this last, after every other route.
    static.install(app)
    return app
