from __future__ import annotations

import collections
import multiprocessing as mp
import os
import signal
import threading
from pathlib import Path

import pytest
from sqlalchemy import func, select

from db import Database, queue
from db.models import Job
from tests.runner.helpers import TEST_KINDS, enqueue_work, job, wait_for
from workers.runner.local import WorkerPool, WorkerSettings, worker_loop

FAST = dict(poll_s=0.05, tick_s=0.05, heartbeat_s=0.3, stale_after_s=30.0, hard_cancel_s=1.0)


@pytest.fixture(autouse=True)
def _test_kinds(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("DRIVELAB_JOB_MODULES", TEST_KINDS)


def _statuses(db: Database) -> dict[str, int]:
    with db.read() as s:
        rows = s.execute(select(Job.status, func.count()).group_by(Job.status)).all()
    return {k: v for k, v in rows}


def test_four_workers_run_200_jobs_exactly_once(db: Database, db_url: str, tmp_path: Path) -> None:
    out = tmp_path / "ran.txt"
    ids = enqueue_work(db, 200, out=str(out), seconds=0.01)
    pool = WorkerPool(db_url, 4, WorkerSettings(exit_when_idle=True, **FAST))
    pool.start()
    pool.join(timeout=240)
    assert pool.alive() == 0
    pool.stop()
    lines = out.read_text().split("\n")[:-1]
    counts = collections.Counter(int(line.split()[0]) for line in lines)
    assert sorted(counts) == ids
    assert set(counts.values()) == {1}
    assert _statuses(db) == {"succeeded": 200}
    with db.read() as s:
        assert set(s.scalars(select(Job.attempts))) == {1}
    assert len({line.split()[1] for line in lines}) > 1  # the work was actually shared


def _run_worker(url: str, worker_id: str, settings: WorkerSettings) -> None:
    from db import open_database

    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    worker_loop(open_database(url, migrate=False), worker_id, threading.Event(), settings)


def test_killed_worker_job_is_requeued_after_timeout(db: Database, db_url: str) -> None:
    [a] = enqueue_work(db, 1, seconds=60)
    settings = WorkerSettings(**{**FAST, "stale_after_s": 1.5})
    ctx = mp.get_context("spawn")
    victim = ctx.Process(target=_run_worker, args=(db_url, "victim", settings))
    victim.start()
    wait_for(lambda: job(db, a).status == "running" and job(db, a).progress > 0)
    assert victim.pid is not None
    os.kill(victim.pid, signal.SIGKILL)  # no chance to clean up: like a lost machine
    victim.join(10)
    assert job(db, a).status == "running"  # still looks running until the timeout
    wait_for(lambda: queue.requeue_stale(db, 1.5)["requeued"] == [a], timeout=20)
    j = job(db, a)
    assert j.status == "queued" and j.worker_id is None and j.attempts == 1


def test_cancel_stops_a_running_job_within_seconds(db: Database) -> None:
    [a] = enqueue_work(db, 1, seconds=120)
    stop = threading.Event()
    t = threading.Thread(target=worker_loop, args=(db, "w", stop, WorkerSettings(**FAST)))
    t.start()
    try:
        wait_for(lambda: job(db, a).status == "running")
        with db.write() as s:
            queue.request_cancel(s, a)
        wait_for(lambda: job(db, a).status == "cancelled", timeout=10)
    finally:
        stop.set()
        t.join(30)
    assert not t.is_alive()


def test_job_ignoring_cancel_is_stopped_hard_and_worker_restarted(
    db: Database, db_url: str
) -> None:
    [a] = enqueue_work(db, 1, seconds=120, ignore_stop=True)
    [b] = enqueue_work(db, 1, seconds=0.0)
    pool = WorkerPool(db_url, 1, WorkerSettings(**FAST))
    pool.start()
    try:
        wait_for(lambda: job(db, a).status == "running")
        first_pid = next(iter(pool._procs.values())).pid
        with db.write() as s:
            queue.request_cancel(s, a)
        wait_for(lambda: job(db, a).status == "cancelled", timeout=20)
        assert "ignored the stop flag" in job(db, a).error
        # The pool replaced the worker, which goes on with the queue.
        wait_for(lambda: job(db, b).status == "succeeded", timeout=60)
        assert next(iter(pool._procs.values())).pid != first_pid
    finally:
        pool.stop()


def test_failure_is_recorded_and_retry_requeues(db: Database) -> None:
    [a] = enqueue_work(db, 1, fail=True)
    stop = threading.Event()
    worker_loop(db, "w", stop, WorkerSettings(exit_when_idle=True, **FAST))
    j = job(db, a)
    assert j.status == "failed" and "asked to fail" in j.error and "attempt 1" in j.log_tail
    with db.write() as s:
        queue.retry(s, a)
    assert job(db, a).status == "queued"


def test_pool_stop_leaves_no_job_running(db: Database, db_url: str) -> None:
    ids = enqueue_work(db, 2, seconds=120)
    pool = WorkerPool(db_url, 2, WorkerSettings(**FAST))
    pool.start()
    wait_for(lambda: all(job(db, i).status == "running" for i in ids), timeout=60)
    requeued = pool.stop(grace_s=20)
    assert _statuses(db) == {"queued": 2}
    assert all(job(db, i).attempts == 0 for i in ids)
    assert requeued == []  # the workers gave their jobs back themselves


def test_workers_stop_when_their_parent_is_killed(db: Database, db_url: str) -> None:
    import subprocess
    import sys

    [a] = enqueue_work(db, 1, seconds=120)
    env = {**os.environ, "DRIVELAB_DB_URL": db_url, "PYTHONPATH": str(Path.cwd())}
    parent = subprocess.Popen(
        [sys.executable, "-m", "workers.cli.main", "worker", "-n", "1"],
        env=env,
        stderr=subprocess.DEVNULL,
    )
    try:
        wait_for(lambda: job(db, a).status == "running", timeout=60)
        child_pid = int(str(job(db, a).worker_id).split(":")[1])
        parent.kill()  # SIGKILL: the pool cannot tell its workers anything
        parent.wait(10)
        wait_for(lambda: job(db, a).status == "queued", timeout=30)
        assert job(db, a).attempts == 0  # given back, not lost

        def gone() -> bool:
            try:
                os.kill(child_pid, 0)
            except ProcessLookupError:
                return True
            return False

        wait_for(gone, timeout=30)
    finally:
        if parent.poll() is None:
            parent.kill()


def test_a_job_that_kills_its_worker_fails_once_its_attempts_are_used(
    db: Database, db_url: str
) -> None:
    with db.write() as s:
        a = queue.enqueue(s, "test-work", {"crash": True}, max_attempts=2).id
    pool = WorkerPool(db_url, 1, WorkerSettings(**FAST))
    pool.start()
    try:
        # Each crash takes the worker with it; the pool puts the job back and starts another.
        wait_for(lambda: job(db, a).status == "failed", timeout=90)
    finally:
        pool.stop()
    j = job(db, a)
    assert j.attempts == 2 and "gave up after 2 attempts" in j.error


def test_a_worker_lost_while_the_pool_stops_is_not_replaced(
    db: Database, db_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The pool's monitor replaces a dead worker; if stop() comes while it is doing so, no
    replacement may start (a non-daemon worker started after stop() outlives the pool and
    holds the interpreter's exit)."""
    import workers.runner.local as local

    noticed, go_on = threading.Event(), threading.Event()
    real = local.queue.release_workers

    def slow_release(db: Database, ids: list[str], message: str, crashed: bool) -> list[int]:
        if crashed:  # the monitor, about to replace the dead worker
            noticed.set()
            go_on.wait(30)
        return real(db, ids, message, crashed=crashed)

    monkeypatch.setattr(local.queue, "release_workers", slow_release)
    pool = WorkerPool(db_url, 1, WorkerSettings(**FAST))
    pool.start()
    (first,) = pool._procs.values()
    wait_for(lambda: first.pid is not None and first.is_alive(), timeout=60)
    os.kill(first.pid, signal.SIGKILL)
    assert noticed.wait(60)
    stopper = threading.Thread(target=pool.stop, kwargs={"grace_s": 5.0})
    stopper.start()
    wait_for(pool._stopping.is_set, timeout=10)
    go_on.set()
    stopper.join(60)
    assert not stopper.is_alive()
    assert pool.alive() == 0 and list(pool._procs.values()) == [first]
    assert monitor_done(pool)


def monitor_done(pool: WorkerPool) -> bool:
    """The monitor got past the release (it did not die of an error before the check)."""
    return pool._monitor is not None and not pool._monitor.is_alive() and pool._stopping.is_set()
