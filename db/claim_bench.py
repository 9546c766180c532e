"""How fast workers drain the job queue: N worker processes claim and finish empty jobs.

    python -m db.claim_bench                       # SQLite file in a temporary folder
    python -m db.claim_bench --db postgresql+psycopg://user@host/db   # an EMPTY database

Each worker is its own process with its own engine, as real workers are, and loops
claim -> finish until the queue is empty. A job does nothing, so this measures the queue
itself: claims per second is jobs / wall time. The report also says whether every job ran
exactly once (the property `tests/db/test_claims.py` asserts).
"""

from __future__ import annotations

import argparse
import collections
import json
import multiprocessing
import tempfile
import time
from pathlib import Path
from typing import Any

from sqlalchemy import func, select

from db import open_database, queue
from db.models import Job

DEFAULT_WORKERS = 8
DEFAULT_JOBS = 2000


def _worker(url: str, worker_id: str, ready: Any, results: Any) -> None:
    db = open_database(url, migrate=False)
    claimed: list[int] = []
    try:
        ready.wait()  # every process starts claiming at once
        misses = 0
        while misses < 3:
            job = queue.claim(db, worker_id)
            if job is None:
                # None also means "lost every race of one claim call" while others still
                # drain: look again before calling the queue empty.
                misses += 1
                continue
            misses = 0
            claimed.append(job.id)
            if not queue.finish(db, job.id, worker_id, "succeeded"):
                raise RuntimeError(f"{worker_id} lost job {job.id} it had claimed")
        results.put((worker_id, claimed, ""))
    except Exception as exc:
        results.put((worker_id, claimed, f"{type(exc).__name__}: {exc}"))
    finally:
        db.dispose()


def run(url: str, workers: int = DEFAULT_WORKERS, jobs: int = DEFAULT_JOBS) -> dict[str, Any]:
    """Enqueue `jobs` jobs in an empty database at `url`, drain them with `workers`
    processes; the figures and the exactly-once check."""
    db = open_database(url)
    try:
        with db.read() as s:
            if s.scalar(select(func.count()).select_from(Job)):
                raise SystemExit(f"the database at {url} already has jobs: give an empty one")
        with db.write() as s:
            enqueued = [job.id for job in queue.enqueue_many(s, "noop", [{}] * jobs)]
        # Fresh processes (no inherited connections), forked from a server that imported
        # this module once: 8 spawned interpreters each importing SQLAlchemy and the models
        # cost more than the claims on a small machine (and are not what is measured).
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(["db.queue"])
        ready = ctx.Barrier(workers + 1)
        results = ctx.Queue()
        procs = [
            ctx.Process(target=_worker, args=(url, f"bench-{i}", ready, results), daemon=True)
            for i in range(workers)
        ]
        for p in procs:
            p.start()
        ready.wait(timeout=300)  # all have started and opened the database
        t0 = time.perf_counter()
        per_worker: list[list[int]] = []
        errors: list[str] = []
        for _ in procs:
            worker_id, got_ids, error = results.get(timeout=600)
            per_worker.append(got_ids)
            if error:
                errors.append(f"{worker_id}: {error}")
        wall_s = time.perf_counter() - t0
        for p in procs:
            p.join(timeout=60)
        if errors:
            raise RuntimeError("workers failed: " + "; ".join(errors))
        counts = collections.Counter(i for got in per_worker for i in got)
        with db.read() as s:
            statuses = {
                status: int(n)
                for status, n in s.execute(select(Job.status, func.count()).group_by(Job.status))
            }
            max_attempts = s.scalar(select(func.max(Job.attempts)))
        return {
            "store": db.engine.dialect.name,
            "workers": workers,
            "jobs": jobs,
            "wall_s": round(wall_s, 3),
            "claims_per_s": round(jobs / wall_s, 1),
            "per_worker": [len(got) for got in per_worker],
            "exactly_once": (
                sorted(counts) == sorted(enqueued)
                and set(counts.values()) == {1}
                and statuses == {"succeeded": jobs}
                and max_attempts == 1
            ),
            "claimed_ids": counts,
            "statuses": statuses,
        }
    finally:
        db.dispose()


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--db", help="database URL (an empty database); default: a temporary SQLite")
    ap.add_argument("--workers", type=int, default=DEFAULT_WORKERS)
    ap.add_argument("--jobs", type=int, default=DEFAULT_JOBS)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        url = args.db or f"sqlite:///{Path(tmp) / 'claims.db'}"
        out = run(url, args.workers, args.jobs)
    out.pop("claimed_ids")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
