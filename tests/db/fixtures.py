"""Fixtures shared by the service tests (db, runner, jobs, backend)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from db import Database, open_database
from tests import pg


@pytest.fixture
def db_url(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    """An SQLite file in a temporary DRIVELAB_HOME (the environment cleared of store settings).

    A conftest that says `db_url = fixtures.any_db_url` runs its tests on every store."""
    return _sqlite_url(tmp_path, monkeypatch)


def _sqlite_url(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    home = tmp_path / "home"
    monkeypatch.setenv("DRIVELAB_HOME", str(home))
    monkeypatch.delenv("DRIVELAB_DB_URL", raising=False)
    monkeypatch.delenv("DRIVELAB_ADMIN_TOKEN", raising=False)
    return f"sqlite:///{home / 'drivelab.db'}"


STORES = ["sqlite", "postgresql"]


@pytest.fixture(params=STORES)
def any_db_url(
    request: pytest.FixtureRequest, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> str:
    """The URL of a new database on each store: an SQLite file, or a PostgreSQL database
    already migrated (a copy of the session's template), dropped after the test."""
    sqlite_url = _sqlite_url(tmp_path, monkeypatch)
    if request.param == "sqlite":
        return sqlite_url
    if request.node.get_closest_marker("sqlite_only"):
        pytest.skip("sqlite_only: a slow learner job; the store tests cover PostgreSQL")
    server = request.getfixturevalue("pg_server")
    url: str = server.new_database(pg.TEMPLATE)
    request.addfinalizer(lambda: server.drop_database(url))
    return url


@pytest.fixture(params=STORES)
def blank_db_url(
    request: pytest.FixtureRequest, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> str:
    """The URL of an empty database (no schema) on each store, for the migration tests."""
    sqlite_url = _sqlite_url(tmp_path, monkeypatch)
    if request.param == "sqlite":
        return sqlite_url
    server = request.getfixturevalue("pg_server")
    url: str = server.new_database()
    request.addfinalizer(lambda: server.drop_database(url))
    return url


@pytest.fixture
def db(db_url: str) -> Iterator[Database]:
    database = open_database(db_url)
    yield database
    database.dispose()


def make_run(db: Database, name: str = "r", status: str = "queued") -> int:
    """An experiment with one run in it, written directly (no training job); its id."""
    from db.models import Experiment, Run

    with db.write() as s:
        exp = Experiment(name=f"exp-{name}")
        s.add(exp)
        s.flush()
        run = Run(experiment_id=exp.id, name=name, config={}, status=status)
        s.add(run)
        s.flush()
        return run.id
