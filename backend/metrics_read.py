"""Reading a run's metric series fast: the hot path of every dashboard poll.

Metric points are append-only (a replayed step is ignored, never updated), so the series
after step k is identified by how many points there are and the newest step. A request
first asks the database for that pair (one index range count, well under a millisecond),
then serves the encoded answer from a small cache when the pair is unchanged, and answers
`304 Not Modified` to a client that already holds it (ETag).
"""

from __future__ import annotations

import json
import math
import threading
from collections import OrderedDict
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from db.models import MetricPoint

Key = tuple[int, int, tuple[str, ...], int]


class MetricsCache:
    def __init__(self, max_entries: int = 64, max_bytes: int = 64 * 1024 * 1024) -> None:
        self.max_entries = max_entries
        self.max_bytes = max_bytes
        self._items: OrderedDict[Key, tuple[tuple[int, int], bytes]] = OrderedDict()
        self._bytes = 0
        self._lock = threading.Lock()

    def get(self, key: Key, version: tuple[int, int]) -> bytes | None:
        with self._lock:
            hit = self._items.get(key)
            if hit is None or hit[0] != version:
                return None
            self._items.move_to_end(key)
            return hit[1]

    def put(self, key: Key, version: tuple[int, int], body: bytes) -> None:
        if len(body) > self.max_bytes // 4:
            return
        with self._lock:
            old = self._items.pop(key, None)
            if old is not None:
                self._bytes -= len(old[1])
            self._items[key] = (version, body)
            self._bytes += len(body)
            while len(self._items) > self.max_entries or self._bytes > self.max_bytes:
                _, (_, dropped) = self._items.popitem(last=False)
                self._bytes -= len(dropped)


def _filter(run_id: int, since_step: int, names: tuple[str, ...]) -> list[Any]:
    cond = [MetricPoint.run_id == run_id, MetricPoint.step > since_step]
    if names:
        cond.append(MetricPoint.name.in_(names))
    return cond


def version(
    session: Session, run_id: int, since_step: int, names: tuple[str, ...]
) -> tuple[int, int]:
    row = session.execute(
        select(func.count(), func.max(MetricPoint.step)).where(*_filter(run_id, since_step, names))
    ).one()
    return int(row[0]), int(row[1] if row[1] is not None else -1)


def _rows(session: Session, key: Key) -> list[tuple[str, int, float]]:
    run_id, since_step, names, limit = key
    conn = session.connection()
    if conn.dialect.name == "sqlite" and not names:
        # The sqlite3 cursor directly: SQLAlchemy's row objects cost 3x the query here.
        cur = conn.connection.driver_connection.execute(  # type: ignore[union-attr]
            "SELECT name, step, value FROM metrics WHERE run_id = ? AND step > ?"
            " ORDER BY step, name LIMIT ?",
            (run_id, since_step, limit),
        )
        return cur.fetchall()
    q = (
        select(MetricPoint.name, MetricPoint.step, MetricPoint.value)
        .where(*_filter(run_id, since_step, names))
        .order_by(MetricPoint.step, MetricPoint.name)
        .limit(limit)
    )
    return [tuple(r) for r in session.execute(q)]  # type: ignore[misc]


def encode(session: Session, key: Key) -> bytes:
    run_id, since_step, _, _ = key
    series: dict[str, tuple[list[int], list[float | None]]] = {}
    last: int | None = None
    for name, step, value in _rows(session, key):
        s = series.get(name)
        if s is None:
            s = series[name] = ([], [])
        s[0].append(step)
        s[1].append(value if math.isfinite(value) else None)
        last = step
    body = {
        "run_id": run_id,
        "since_step": since_step,
        "last_step": last,
        "series": {k: {"step": a, "value": b} for k, (a, b) in series.items()},
    }
    return json.dumps(body, separators=(",", ":")).encode()


async def read(session: Session, cache: MetricsCache, key: Key) -> tuple[bytes, str]:
    """(JSON body, ETag) of the series for `key`.

    Runs on the event loop: the version check and a cache hit take well under a
    millisecond and never wait on a lock (WAL readers do not), and skipping the thread-pool
    trip is what lets one process serve a dashboard poll storm. Encoding a changed series
    can take longer, so that part goes to a worker thread.
    """
    from fastapi.concurrency import run_in_threadpool

    ver = version(session, key[0], key[1], key[2])
    etag = f'"m{key[0]}-{ver[0]}-{ver[1]}-{abs(hash(key)) % 10**8}"'
    body = cache.get(key, ver)
    if body is None:
        body = await run_in_threadpool(encode, session, key)
        cache.put(key, ver, body)
    return body, etag
