"""Reading a run's metric series fast: the hot path of every dashboard poll.

A request looks up the run and its metric revision (`db.revisions`) in one primary-key
read, then serves the encoded answer from the response cache while that revision is
unchanged, and answers `304 Not Modified` to a client that already holds it (ETag).

Metric points are append-only (a replayed step is ignored, never updated), so when a
training adds an update the cached answer is extended, not rebuilt: the new points are read
and appended to each series' encoded numbers, a small fraction of the interpreter's time
that encoding 10 k points again takes, time in which every other request waits (`python -m
backend.bench`: metric_append_ms, metric_encode_ms; figures in the README, "Service").

The extension is taken only when it is provably complete: the revision counts every
inserted, changed or deleted point of the run, so if it grew by exactly the number of new
points found after the old answer's last step, nothing else changed. Otherwise (or for a
`names` filter, whose revision also counts other names) the answer is encoded afresh.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.response_cache import VersionedCache
from db import revisions
from db.engine import Database
from db.models import MetricPoint, Run

Key = tuple[int, int, tuple[str, ...], int]  # run id, since step, names, limit
Row = tuple[str, int, float | None]


@dataclass(frozen=True)
class Series:
    """One answer: its body, and what extending it needs."""

    version: int | None
    body: bytes
    count: int  # points in it
    last_step: int | None
    at_last: frozenset[str]  # names with a point at last_step
    encoded: dict[str, tuple[str, str]]  # name -> (steps, values), comma-separated JSON

    @property
    def nbytes(self) -> int:
        return len(self.body) + sum(len(a) + len(b) for a, b in self.encoded.values())


def run_revision(db: Database, run_id: int) -> tuple[bool, int | None]:
    """(the run exists, the revision of its metric points; None where none are kept)."""
    if not db.has_lookup:
        with db.read() as session:
            return session.get(Run, run_id) is not None, None
    row = db.lookup(
        "SELECT coalesce(v.rev, 0) FROM runs r LEFT JOIN revisions v ON v.name = ? WHERE r.id = ?",
        (revisions.metrics(run_id), run_id),
    )
    return (row is not None), (int(row[0]) if row is not None else None)


INLINE_POINTS = 2000  # built on the event loop up to this many points (a few ms)


def _points_after(db: Database, key: Key) -> int:
    """How many points the answer would hold (an index range count: cheap when few)."""
    if not db.has_lookup or key[2]:
        return INLINE_POINTS + 1  # not cheap to know: assume many
    row = db.lookup(
        "SELECT count(*) FROM (SELECT 1 FROM metrics WHERE run_id = ? AND step > ? LIMIT ?) AS p",
        (key[0], key[1], INLINE_POINTS + 1),
    )
    return int(row[0]) if row else 0


def _rows(session: Session, key: Key, from_step: int | None = None) -> list[Row]:
    """Points of `key` in (step, name) order, at most its limit; with `from_step`, those at
    or after that step (at most one more than the limit: enough to see there are too many)."""
    run_id, since_step, names, limit = key
    if from_step is not None:
        limit += 1
    conn = session.connection()
    if conn.dialect.name == "sqlite" and not names:
        # The sqlite3 cursor directly: SQLAlchemy's row objects cost 3x the query here.
        if from_step is None:
            sql = "SELECT name, step, value FROM metrics WHERE run_id = ? AND step > ?"
            params: tuple[int, ...] = (run_id, since_step)
        else:
            sql = "SELECT name, step, value FROM metrics WHERE run_id = ? AND step >= ?"
            params = (run_id, from_step)
        cur = conn.connection.driver_connection.execute(  # type: ignore[union-attr]
            sql + " ORDER BY step, name LIMIT ?", (*params, limit)
        )
        return cur.fetchall()
    cond: list[Any] = [MetricPoint.run_id == run_id]
    cond.append(
        MetricPoint.step > since_step if from_step is None else MetricPoint.step >= from_step
    )
    if names:
        cond.append(MetricPoint.name.in_(names))
    q = (
        select(MetricPoint.name, MetricPoint.step, MetricPoint.value)
        .where(*cond)
        .order_by(MetricPoint.step, MetricPoint.name)
        .limit(limit)
    )
    return [tuple(r) for r in session.execute(q)]  # type: ignore[misc]


def _numbers(values: list[Any]) -> str:
    """Comma-separated JSON numbers; NaN and infinities (not JSON) become null."""
    text = json.dumps(values, separators=(",", ":"))[1:-1]
    if "N" in text or "I" in text:  # NaN, Infinity: finite numbers never spell these
        text = ",".join(json.dumps(v) if v is None or math.isfinite(v) else "null" for v in values)
    return text


def _group(rows: list[Row]) -> dict[str, tuple[list[int], list[float | None]]]:
    series: dict[str, tuple[list[int], list[float | None]]] = {}
    for name, step, value in rows:
        s = series.get(name)
        if s is None:
            s = series[name] = ([], [])
        s[0].append(step)
        s[1].append(value)
    return series


def _finish(
    key: Key,
    version: int | None,
    count: int,
    last: int | None,
    encoded: dict[str, tuple[str, str]],
    at_last: frozenset[str],
) -> Series:
    run_id, since_step, _, _ = key
    parts = [
        f'{json.dumps(name)}:{{"step":[{steps}],"value":[{values}]}}'
        for name, (steps, values) in encoded.items()
    ]
    body = (
        f'{{"run_id":{run_id},"since_step":{since_step},"last_step":{json.dumps(last)},'
        f'"series":{{{",".join(parts)}}}}}'
    ).encode()
    return Series(version, body, count, last, at_last, encoded)


def _full(session: Session, key: Key, version: int | None) -> Series:
    rows = _rows(session, key)
    encoded = {
        name: (",".join(map(str, steps)), _numbers(values))
        for name, (steps, values) in _group(rows).items()
    }
    last = rows[-1][1] if rows else None
    at_last = frozenset(r[0] for r in rows if r[1] == last)
    return _finish(key, version, len(rows), last, encoded, at_last)


def _extended(session: Session, key: Key, old: Series, version: int) -> Series | None:
    """`old` with the points added since, or None when that would not be the whole change."""
    if old.version is None or old.last_step is None or key[2]:
        return None
    new = [
        r
        for r in _rows(session, key, old.last_step)
        if not (r[1] == old.last_step and r[0] in old.at_last)
    ]
    if version - old.version != len(new) or old.count + len(new) > key[3]:
        return None
    if not new:
        return Series(version, old.body, old.count, old.last_step, old.at_last, old.encoded)
    encoded = dict(old.encoded)
    for name, (steps, values) in _group(new).items():
        st, va = ",".join(map(str, steps)), _numbers(values)
        was = encoded.get(name)
        encoded[name] = (st, va) if was is None else (f"{was[0]},{st}", f"{was[1]},{va}")
    last = new[-1][1]
    at_last = frozenset(r[0] for r in new if r[1] == last)
    if last == old.last_step:
        at_last |= old.at_last
    return _finish(key, version, old.count + len(new), last, encoded, at_last)


def extend(db: Database, key: Key, old: Series) -> Series | None:
    """`old` brought up to date by appending, in one read snapshot; None when it cannot be."""
    with db.read() as session:
        version = revisions.in_session(session, revisions.metrics(key[0]))
        return None if version is None else _extended(session, key, old, version)


def build(db: Database, key: Key, old: Series | None = None) -> Series:
    """The answer for `key`, extending `old` when that is exact; in one read snapshot."""
    with db.read() as session:
        version = revisions.in_session(session, revisions.metrics(key[0]))
        if old is not None and version is not None:
            extended = _extended(session, key, old, version)
            if extended is not None:
                return extended
        return _full(session, key, version)


async def read(
    db: Database, cache: VersionedCache[Series], key: Key
) -> tuple[bytes, str | None] | None:
    """(JSON body, ETag or None) of the series for `key`; None when the run is unknown.

    On the event loop, with no session: the revision lookup and a cache hit take
    microseconds and never wait on a lock (WAL readers do not), and skipping the thread-pool
    trip and the session is what lets one process serve a dashboard poll storm. Encoding a
    whole answer takes milliseconds, so that part goes to a worker thread.
    """
    from fastapi.concurrency import run_in_threadpool

    exists, version = run_revision(db, key[0])
    if not exists:
        return None

    async def make(old: Series | None) -> Series:
        # Appending a training update reads a few rows: on the loop, at once. In a thread it
        # would wait for the interpreter lock at each of its database calls while the loop
        # serves the requests that wait for it.
        if old is not None:
            extended = extend(db, key, old)
            if extended is not None:
                return extended
        # A dashboard's poll for the points since its last one reads a handful: on the loop
        # too. Only a long series goes to a thread.
        if _points_after(db, key) <= INLINE_POINTS:
            return build(db, key)
        return await run_in_threadpool(build, db, key)

    entry = await cache.get(("metrics", key), version, make)
    return entry.body, cache.etag("m", entry, key)
