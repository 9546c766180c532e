from __future__ import annotations

from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import Connection, text

from db import open_database, revisions
from db.engine import make_engine
from db.migrate import current_revision, head_revision, upgrade
from db.models import Base


def _triggers(conn: Connection) -> set[str]:
    """Names of the triggers in the database (not part of the models: compare_metadata cannot
    see them)."""
    if conn.dialect.name == "postgresql":
        sql = "SELECT tgname FROM pg_trigger WHERE NOT tgisinternal"
    else:
        sql = "SELECT name FROM sqlite_master WHERE type = 'trigger'"
    return set(conn.execute(text(sql)).scalars())


def test_head_schema_matches_models(db_url: str) -> None:
    database = open_database(db_url)
    try:
        assert current_revision(database.engine) == head_revision()
        with database.engine.connect() as conn:
            mc = MigrationContext.configure(conn, opts={"compare_type": True})
            assert compare_metadata(mc, Base.metadata) == []
            assert set(revisions.TRIGGER_NAMES) <= _triggers(conn)
    finally:
        database.dispose()


def test_upgrade_from_first_schema_keeps_data(blank_db_url: str) -> None:
    db_url = blank_db_url
    engine = make_engine(db_url)
    upgrade(engine, "0001")
    now = "2026-01-01 00:00:00"
    with engine.begin() as c:
        c.execute(
            text(
                "INSERT INTO jobs (id, kind, params, status, priority, progress, message,"
                " attempts, max_attempts, cancel_requested, error, result, created_at,"
                " updated_at) VALUES (1, 'train', '{\"run_id\": 1}', 'succeeded', 0, 1.0, '',"
                " 1, 3, FALSE, '', '{}', :t, :t)"
            ),
            {"t": now},
        )
        c.execute(
            text(
                "INSERT INTO experiments (id, name, description, created_at)"
                " VALUES (1, 'e', '', :t)"
            ),
            {"t": now},
        )
        c.execute(
            text(
                "INSERT INTO runs (id, experiment_id, name, config, seed, status, job_id,"
                " last_step, created_at, updated_at) VALUES (1, 1, 'r', '{}', 3, 'succeeded', 1,"
                " 20, :t, :t)"
            ),
            {"t": now},
        )
        c.execute(
            text(
                "INSERT INTO metrics (run_id, step, name, value) VALUES (1, 10, 'loss', 0.5),"
                " (1, 20, 'loss', 0.25)"
            )
        )
        if c.dialect.name == "postgresql":
            # Rows written with explicit ids leave the id sequences behind.
            for table in ("jobs", "experiments", "runs"):
                c.execute(text(f"SELECT setval(pg_get_serial_sequence('{table}', 'id'), 1)"))
    upgrade(engine)
    assert current_revision(engine) == head_revision()
    with engine.connect() as c:
        # The rebuilt jobs table kept its rows, and rows pointing at it kept their pointers.
        assert c.execute(text("SELECT kind, log_tail, after_job_id FROM jobs")).all() == [
            ("train", "", None)
        ]
        assert c.execute(text("SELECT job_id, seed FROM runs")).all() == [(1, 3)]
        assert c.execute(text("SELECT count(*) FROM metrics")).scalar() == 2
        if c.dialect.name == "sqlite":
            assert c.execute(text("PRAGMA integrity_check")).scalar() == "ok"
        assert set(revisions.TRIGGER_NAMES) <= _triggers(c)
    engine.dispose()
    # And the upgraded database works through the models.
    database = open_database(db_url)
    from db import queue

    with database.write() as s:
        job = queue.enqueue(s, "demos", {}, after_job_id=1)
    assert queue.claim(database, "w") is not None and job.id == 2
    database.dispose()
