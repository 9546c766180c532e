"""Change counters of tables, for caches that must never serve a stale answer.

Triggers bump a row of `revisions` in the same transaction as each change, so a reader's
single primary-key lookup says whether anything it cached from `runs`, or from one run's
metric points, has changed since. On SQLite they run for each row; on PostgreSQL once a
statement, over its transition table (one counter update per statement and run, by the
number of rows it changed), so both count the same. SQLite in memory keeps no counters:
`current` returns None there, and callers compute every answer afresh.

The triggers live on `runs` and `metrics`. A migration that rebuilds either table (an
Alembic batch operation copies and drops it on SQLite) drops its triggers with it and must
create them again with `create_triggers`; `tests/db/test_migrations.py` checks they exist.
On PostgreSQL a batch operation alters the table in place and its triggers stay.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from sqlalchemy.orm import Session

    from db.engine import Database

RUNS = "runs"
_REVISION_SQL = "SELECT rev FROM revisions WHERE name = ?"
_PG_REVISION_SQL = "SELECT rev FROM revisions WHERE name = %s"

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


def trigger_sql(dialect: str = "sqlite") -> list[str]:
    if dialect == "postgresql":
        return _pg_trigger_sql()
    return [
        f"CREATE TRIGGER IF NOT EXISTS {name} AFTER {event} ON {table} FOR EACH ROW BEGIN"
        f" INSERT INTO revisions (name, rev) VALUES ({expr}, 1)"
        " ON CONFLICT (name) DO UPDATE SET rev = rev + 1; END"
        for name, table, event, expr in _TRIGGERS
    ]


PG_FUNCTION = "drivelab_bump_revisions"


def _pg_trigger_sql() -> list[str]:
    # One function for all six: every trigger names its transition table `changed`.
    # GROUP BY: an upsert may not touch one row twice in a statement.
    function = f"""CREATE OR REPLACE FUNCTION {PG_FUNCTION}() RETURNS trigger
LANGUAGE plpgsql AS $$
BEGIN
    IF TG_TABLE_NAME = 'runs' THEN
        INSERT INTO revisions (name, rev)
        SELECT 'runs', count(*) FROM changed HAVING count(*) > 0
        ON CONFLICT (name) DO UPDATE SET rev = revisions.rev + EXCLUDED.rev;
    ELSE
        INSERT INTO revisions (name, rev)
        SELECT 'metrics:' || run_id, count(*) FROM changed GROUP BY run_id ORDER BY run_id
        ON CONFLICT (name) DO UPDATE SET rev = revisions.rev + EXCLUDED.rev;
    END IF;
    RETURN NULL;
END
$$"""
    out = [function]
    for name, table, event, _expr in _TRIGGERS:
        rows = "OLD" if event == "DELETE" else "NEW"
        out.append(f"DROP TRIGGER IF EXISTS {name} ON {table}")
        out.append(
            f"CREATE TRIGGER {name} AFTER {event} ON {table}"
            f" REFERENCING {rows} TABLE AS changed FOR EACH STATEMENT"
            f" EXECUTE FUNCTION {PG_FUNCTION}()"
        )
    return out


def create_triggers(execute: Any, dialect: str = "sqlite") -> None:
    """`execute(sql)` each trigger (e.g. `op.execute` in a migration), for `dialect`
    (`op.get_bind().dialect.name`): "sqlite" or "postgresql"."""
    for sql in trigger_sql(dialect):
        execute(sql)


def drop_triggers(execute: Any, dialect: str = "sqlite") -> None:
    for name, table, _event, _expr in _TRIGGERS:
        execute(f"DROP TRIGGER IF EXISTS {name}" + (f" ON {table}" if dialect != "sqlite" else ""))
    if dialect == "postgresql":
        execute(f"DROP FUNCTION IF EXISTS {PG_FUNCTION}()")


def current(db: Database, name: str) -> int | None:
    """The revision `name` (0 before its first change), or None where none are kept."""
    if not db.has_lookup:
        return None
    row = db.lookup(_REVISION_SQL, (name,))
    return int(row[0]) if row else 0


def in_session(session: Session, name: str) -> int | None:
    """The revision `name` as the session sees it (None where none are kept), to label the
    rows read beside it. On SQLite the whole transaction is one snapshot. On PostgreSQL
    (read committed) each statement is: read the revision BEFORE the rows, so that the rows
    are at least as new as the label, and a cache never keeps an answer older than it says.
    """
    conn = session.connection()
    dialect = conn.dialect.name
    if dialect == "postgresql":
        rev = conn.exec_driver_sql(_PG_REVISION_SQL, (name,)).scalar()
        return int(rev) if rev is not None else 0
    if dialect != "sqlite":
        return None
    raw = conn.connection.driver_connection
    row = raw.execute(_REVISION_SQL, (name,)).fetchone()  # type: ignore[union-attr]
    return int(row[0]) if row else 0


DATABASE_ID = "database-id"


def database_id(db: Database) -> int:
    """A random number made once per database and kept in it (a `revisions` row that is
    never bumped): every process serving this database reads the same one, and another
    database has another, so an ETag made of it and a revision is valid in exactly one."""
    import secrets

    from sqlalchemy import text

    with db.write() as s:
        s.execute(
            text("INSERT INTO revisions (name, rev) VALUES (:n, :r) ON CONFLICT (name) DO NOTHING"),
            {"n": DATABASE_ID, "r": secrets.randbelow(2**31 - 1) + 1},
        )
        return int(
            s.execute(
                text("SELECT rev FROM revisions WHERE name = :n"), {"n": DATABASE_ID}
            ).scalar_one()
        )
