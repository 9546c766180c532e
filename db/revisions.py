"""Change counters of tables, for caches that must never serve a stale answer.

On SQLite (the default store) triggers bump a row of `revisions` in the same transaction as
each change, so a reader's single primary-key lookup says whether anything it cached from
`runs`, or from one run's metric points, has changed since. Other databases (and SQLite in
memory) keep no counters: `current` returns None there, and callers compute every answer
afresh.

The triggers live on `runs` and `metrics`. A migration that rebuilds either table (an
Alembic batch operation copies and drops it on SQLite) drops its triggers with it and must
create them again with `create_triggers`; `tests/db/test_migrations.py` checks they exist.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from sqlalchemy.orm import Session

    from db.engine import Database

RUNS = "runs"
_REVISION_SQL = "SELECT rev FROM revisions WHERE name = ?"

# (trigger name, table, event, the revision name as an SQL expression over NEW/OLD)
_TRIGGERS = [
    ("rev_runs_insert", "runs", "INSERT", "'runs'"),
    ("rev_runs_update", "runs", "UPDATE", "'runs'"),
    ("rev_runs_delete", "runs", "DELETE", "'runs'"),
    ("rev_metrics_insert", "metrics", "INSERT", "'metrics:' || NEW.run_id"),
    ("rev_metrics_update", "metrics", "UPDATE", "'metrics:' || NEW.run_id"),
    ("rev_metrics_delete", "metrics", "DELETE", "'metrics:' || OLD.run_id"),
]
TRIGGER_NAMES = tuple(t[0] for t in _TRIGGERS)


def metrics(run_id: int) -> str:
    """The revision name of one run's metric series."""
    return f"metrics:{int(run_id)}"


def trigger_sql() -> list[str]:
    return [
        f"CREATE TRIGGER IF NOT EXISTS {name} AFTER {event} ON {table} FOR EACH ROW BEGIN"
        f" INSERT INTO revisions (name, rev) VALUES ({expr}, 1)"
        " ON CONFLICT (name) DO UPDATE SET rev = rev + 1; END"
        for name, table, event, expr in _TRIGGERS
    ]


def create_triggers(execute: Any) -> None:
    """`execute(sql)` each trigger (e.g. `op.execute` in a migration)."""
    for sql in trigger_sql():
        execute(sql)


def drop_triggers(execute: Any) -> None:
    for name in TRIGGER_NAMES:
        execute(f"DROP TRIGGER IF EXISTS {name}")


def current(db: Database, name: str) -> int | None:
    """The revision `name` (0 before its first change), or None where none are kept."""
    if not db.has_lookup:
        return None
    row = db.lookup(_REVISION_SQL, (name,))
    return int(row[0]) if row else 0


def in_session(session: Session, name: str) -> int | None:
    """The revision `name` as the session's own snapshot sees it (None where none are kept),
    so that it matches the rows read beside it."""
    conn = session.connection()
    if conn.dialect.name != "sqlite":
        return None
    raw = conn.connection.driver_connection
    row = raw.execute(_REVISION_SQL, (name,)).fetchone()  # type: ignore[union-attr]
    return int(row[0]) if row else 0
