from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from fastapi import APIRouter, Request

from backend.schemas import Health
from db.migrate import current_revision

router = APIRouter(tags=["health"])


def _version() -> str:
    try:
        return version("drivelab")
    except PackageNotFoundError:
        return "0"


@router.get("/health", response_model=Health)
def health(request: Request) -> Health:
    """Liveness and the schema revision; needs no token."""
    return Health(
        status="ok",
        schema_revision=current_revision(request.app.state.db.engine),
        version=_version(),
    )
