from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from fastapi import APIRouter, Request
from sqlalchemy import text

from backend.schemas import Health

router = APIRouter(tags=["health"])


def _version() -> str:
    try:
        return version("drivelab")
    except PackageNotFoundError:
        return "0"


VERSION = _version()


@router.get("/health", response_model=Health)
async def health(request: Request) -> Health:
    """Liveness and the schema revision; needs no token.

    Async: monitors poll it, and a one-row read costs less than a thread-pool trip.
    """
    with request.app.state.db.read() as s:
        revision = s.scalar(text("SELECT version_num FROM alembic_version"))
    return Health(status="ok", schema_revision=revision, version=VERSION)
