"""The change counters that the API's response cache trusts: every change bumps them."""

from __future__ import annotations

from sqlalchemy import delete, text, update

from db import Database, metrics, open_database, revisions
from db.models import MetricPoint, Run
from tests.db.fixtures import make_run


def _rev(db: Database, name: str) -> int:
    value = revisions.current(db, name)
    assert value is not None
    return value


def test_every_change_to_runs_bumps_the_runs_revision(db: Database) -> None:
    start = _rev(db, revisions.RUNS)
    run_id = make_run(db)
    assert _rev(db, revisions.RUNS) == start + 1
    with db.write() as s:
        s.execute(update(Run).where(Run.id == run_id).values(status="running"))
    assert _rev(db, revisions.RUNS) == start + 2
    with db.write() as s:
        s.execute(delete(Run).where(Run.id == run_id))
    assert _rev(db, revisions.RUNS) == start + 3


def test_metric_revision_counts_stored_points_only(db: Database) -> None:
    run_id = make_run(db)
    name = revisions.metrics(run_id)
    assert _rev(db, name) == 0
    with db.write() as s:
        assert metrics.record(s, run_id, 10, {"a": 1.0, "b": 2.0}) == 2
    assert _rev(db, name) == 2
    # A replayed update (a resumed training) stores nothing and changes nothing.
    with db.write() as s:
        assert metrics.record(s, run_id, 10, {"a": 1.0, "b": 2.0}) == 0
    assert _rev(db, name) == 2
    with db.write() as s:
        s.execute(update(MetricPoint).where(MetricPoint.name == "a").values(value=5.0))
        s.execute(delete(MetricPoint).where(MetricPoint.name == "b"))
    assert _rev(db, name) == 4
    # Deleting the run cascades to its points, and the counter still only grows.
    with db.write() as s:
        s.execute(delete(Run).where(Run.id == run_id))
    assert _rev(db, name) == 5
    assert _rev(db, revisions.metrics(run_id + 1)) == 0


def test_a_rolled_back_write_changes_no_revision(db: Database) -> None:
    run_id = make_run(db)
    before = (_rev(db, revisions.RUNS), _rev(db, revisions.metrics(run_id)))
    try:
        with db.write() as s:
            metrics.record(s, run_id, 1, {"a": 1.0})
            raise RuntimeError("boom")
    except RuntimeError:
        pass
    assert (_rev(db, revisions.RUNS), _rev(db, revisions.metrics(run_id))) == before


def test_lookup_sees_other_connections_commits_and_cannot_write(db: Database) -> None:
    assert db.has_lookup
    assert db.lookup("SELECT count(*) FROM runs") == (0,)
    make_run(db)
    assert db.lookup("SELECT count(*) FROM runs") == (1,)
    try:
        db.lookup("DELETE FROM runs")
    except Exception as exc:  # sqlite3.OperationalError: the connection is query-only
        assert "readonly" in str(exc) or "read-only" in str(exc) or "query_only" in str(exc)
    else:
        raise AssertionError("the lookup connection wrote")
    assert db.lookup("SELECT count(*) FROM runs") == (1,)


def test_an_in_memory_database_keeps_no_revisions_for_lookups() -> None:
    mem = open_database("sqlite://")
    try:
        assert not mem.has_lookup
        assert revisions.current(mem, revisions.RUNS) is None
        with mem.read() as s:
            assert s.execute(text("SELECT 1")).scalar() == 1
    finally:
        mem.dispose()
