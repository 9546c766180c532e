"""Fixtures shared by the service tests (db, runner, jobs, backend)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from db import Database, open_database


@pytest.fixture
def db_url(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    home = tmp_path / "home"
    monkeypatch.setenv("DRIVELAB_HOME", str(home))
    monkeypatch.delenv("DRIVELAB_DB_URL", raising=False)
    monkeypatch.delenv("DRIVELAB_ADMIN_TOKEN", raising=False)
    return f"sqlite:///{home / 'drivelab.db'}"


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
