"""The store: SQLAlchemy models, engine, migrations and the job queue."""

from __future__ import annotations

from db import studies as _studies  # noqa: F401  (the study tables join Base.metadata)
from db.engine import Database, default_url


def open_database(url: str | None = None, migrate: bool = True) -> Database:
    """Open (creating if needed) the database and bring its schema up to date."""
    database = Database(url or default_url())
    if migrate:
        from db.migrate import upgrade

        upgrade(database.engine)
    database.artifact_dir.mkdir(parents=True, exist_ok=True)
    return database


__all__ = ["Database", "default_url", "open_database"]
