"""Writing a run's metric points: append-only, a replayed step is a no-op."""

from __future__ import annotations

import math
from typing import Any

from sqlalchemy.dialects.sqlite import insert as sqlite_insert
from sqlalchemy.orm import Session

from db.models import Event, MetricPoint, Run


def insert_new(session: Session, rows: list[dict[str, Any]]) -> int:
    """Insert metric points, skipping (run, step, name) keys already stored."""
    dialect = session.get_bind().dialect.name
    if dialect == "sqlite":
        stmt = sqlite_insert(MetricPoint).values(rows).on_conflict_do_nothing()
        return int(session.execute(stmt).rowcount or 0)  # type: ignore[attr-defined]
    if dialect == "postgresql":
        from sqlalchemy.dialects.postgresql import insert as pg_insert

        # psycopg reports no rowcount for this statement (-1): count the rows it returns.
        pg_stmt = pg_insert(MetricPoint).values(rows).on_conflict_do_nothing()
        return len(session.execute(pg_stmt.returning(MetricPoint.step)).all())
    # Any other database: look first (the caller holds the run's job, so no one else writes).
    n = 0
    for row in rows:
        if session.get(MetricPoint, (row["run_id"], row["step"], row["name"])) is None:
            session.add(MetricPoint(**row))
            n += 1
    session.flush()
    return n


def record(
    session: Session,
    run_id: int,
    step: int,
    values: dict[str, float],
    job_id: int | None = None,
) -> int:
    """One update's scalars, the run's newest step and the live-update event, in the
    caller's transaction; returns how many points were new (0: a replayed step).

    A NaN is left out: SQLite stores it as NULL, which the column refuses (the API sends
    infinities, which it does store, as null).
    """
    values = {k: float(v) for k, v in values.items() if not math.isnan(float(v))}
    rows = [{"run_id": run_id, "step": int(step), "name": k, "value": v} for k, v in values.items()]
    if not rows:
        return 0
    n = insert_new(session, rows)
    if n:
        run = session.get(Run, run_id)
        if run is not None and step > run.last_step:
            run.last_step = int(step)
        session.add(
            Event(
                topic="metrics",
                run_id=run_id,
                job_id=job_id,
                # JSON has no infinities (PostgreSQL's json type refuses them): null, as
                # the API sends them.
                data={
                    "run_id": run_id,
                    "step": int(step),
                    "values": {k: v if math.isfinite(v) else None for k, v in values.items()},
                },
            )
        )
    return n
