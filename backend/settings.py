"""Service settings: read from the environment (`DRIVELAB_*`) by pydantic-settings, or
given by `drivelab serve` options and tests."""

from __future__ import annotations

from typing import Annotated

from pydantic import AliasChoices, Field, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

from db.engine import default_url

MiB = 1024 * 1024


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="DRIVELAB_", extra="ignore")

    # DRIVELAB_DB_URL, else the SQLite file in DRIVELAB_HOME (`db.engine.default_url`).
    db_url: str = Field(default_factory=default_url)
    # DRIVELAB_ADMIN_TOKEN; None: the token file in the data folder (made once).
    admin_token: str | None = None
    # DRIVELAB_CORS_ORIGINS, comma-separated. Closed by default: no cross-origin browser
    # access unless origins are listed.
    cors_origins: Annotated[list[str], NoDecode] = Field(default_factory=list)
    # DRIVELAB_MAX_UPLOAD_BYTES: the largest request body taken.
    max_body_bytes: int = Field(
        32 * MiB, ge=0, validation_alias=AliasChoices("max_body_bytes", "DRIVELAB_MAX_UPLOAD_BYTES")
    )
    sse_poll_s: float = 0.2
    migrate: bool = True
    # Encoded answers of the hot reads kept in memory (`backend/response_cache.py`); 0 keeps
    # and shares none, so every request reads and encodes (the benchmark's baseline).
    response_cache_entries: int = 256
    # The viser 3D view's port (`drivelab serve --scene-port`); None: no scene server runs.
    scene_port: int | None = None

    @field_validator("cors_origins", mode="before")
    @classmethod
    def _split(cls, v: object) -> object:
        if isinstance(v, str):
            return [o.strip() for o in v.split(",") if o.strip()]
        return v
