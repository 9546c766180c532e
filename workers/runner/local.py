"""Local workers: N processes, each claiming and running one job at a time.

The pool (`WorkerPool`) restarts a worker process that died, and on stop asks every worker
to give its job back to the queue (a training resumes from its checkpoint on the next
start), then makes sure no job of its workers is left marked running.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import signal
import socket
import threading
import time
from dataclasses import dataclass
from typing import Any

from db import open_database, queue
from db.engine import Database
from workers.runner.context import JobContext
from workers.runner.execute import execute

HARD_CANCEL_EXIT = 75  # a worker that gave up on a job which ignored its cancel flag
PRUNE_EVERY_S = 300.0  # how often a worker trims the live-update log


@dataclass
class WorkerSettings:
    poll_s: float = 0.5
    tick_s: float = 0.25
    heartbeat_s: float = 2.0
    stale_after_s: float = 30.0
    hard_cancel_s: float = 15.0
    max_jobs: int | None = None  # exit after this many jobs (tests, batch use)
    exit_when_idle: bool = False  # exit when nothing is queued (tests, batch use)


def make_worker_id(slot: int | str) -> str:
    return f"{socket.gethostname()}:{os.getpid()}:{slot}"


def _hard_cancel(ctx: JobContext) -> None:
    queue.finish(
        ctx.db,
        ctx.job_id,
        ctx.worker_id,
        "cancelled",
        error=f"cancelled: the job ignored the stop flag for {ctx.hard_cancel_s:.0f} s",
        log_tail=ctx.log_tail(),
    )
    # The job's thread cannot be stopped from outside; the process goes, the pool restarts it.
    os._exit(HARD_CANCEL_EXIT)


def worker_loop(
    db: Database,
    worker_id: str,
    stop: threading.Event,
    settings: WorkerSettings | None = None,
) -> int:
    """Claim and run jobs until `stop` is set; returns how many jobs it ran."""
    from workers.jobs import load_kinds

    settings = settings or WorkerSettings()
    kinds = load_kinds()
    done = 0
    last_sweep = 0.0
    last_prune = time.monotonic()
    while not stop.is_set():
        now = time.monotonic()
        if now - last_sweep > max(settings.heartbeat_s, 1.0):
            # Any worker may sweep: the requeue is one transaction, so two sweeps never
            # requeue the same job twice.
            queue.requeue_stale(db, settings.stale_after_s)
            last_sweep = now
        if now - last_prune > PRUNE_EVERY_S:
            queue.prune_events(db)
            last_prune = now
        claimed = queue.claim(db, worker_id, kinds=list(kinds))
        if claimed is None:
            if settings.exit_when_idle:
                break
            stop.wait(settings.poll_s)
            continue
        execute(
            db,
            claimed,
            worker_id,
            kinds,
            shutdown=stop,
            tick_s=settings.tick_s,
            heartbeat_s=settings.heartbeat_s,
            hard_cancel_s=settings.hard_cancel_s,
            on_hard_cancel=_hard_cancel,
        )
        done += 1
        if settings.max_jobs is not None and done >= settings.max_jobs:
            break
    return done


def stop_with_parent(stop: threading.Event, every_s: float = 1.0) -> None:
    """Set `stop` when the parent process dies (it was killed and could not stop us)."""
    parent = os.getppid()

    def watch() -> None:
        while not stop.wait(every_s):
            if os.getppid() != parent:
                stop.set()

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def _child_main(url: str, slot: int, settings: WorkerSettings) -> None:
    stop = threading.Event()

    def _on_signal(_sig: int, _frame: Any) -> None:
        # Ctrl-C reaches the whole process group: finish cleanly instead of a traceback.
        stop.set()

    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)
    stop_with_parent(stop)
    db = open_database(url, migrate=False)
    try:
        worker_loop(db, make_worker_id(slot), stop, settings)
    finally:
        db.dispose()


class WorkerPool:
    """N worker processes (spawned, so the parent's threads and connections stay its own)."""

    def __init__(self, url: str, n: int = 1, settings: WorkerSettings | None = None) -> None:
        if n < 1:
            raise ValueError("the pool needs at least one worker (--workers 1 or more)")
        self.url = url
        self.n = n
        self.settings = settings or WorkerSettings()
        self._ctx = mp.get_context("spawn")
        self._procs: dict[int, Any] = {}
        self._seen: set[str] = set()
        self._stopping = threading.Event()
        # Held while deciding to start a worker and while stopping: a worker started by the
        # monitor after stop() had killed the others would outlive the pool (non-daemon, it
        # would hold the interpreter's exit).
        self._lock = threading.Lock()
        self._monitor: threading.Thread | None = None

    def _spawn(self, slot: int) -> None:
        proc = self._ctx.Process(
            target=_child_main,
            args=(self.url, slot, self.settings),
            name=f"drivelab-worker-{slot}",
            daemon=False,
        )
        proc.start()
        self._procs[slot] = proc
        self._seen.add(f"{socket.gethostname()}:{proc.pid}:{slot}")

    def start(self) -> None:
        for slot in range(self.n):
            self._spawn(slot)
        self._monitor = threading.Thread(target=self._watch, name="worker-pool", daemon=True)
        self._monitor.start()

    def _watch(self) -> None:
        db = open_database(self.url, migrate=False)
        try:
            while not self._stopping.wait(1.0):
                for slot, proc in list(self._procs.items()):
                    if proc.is_alive() or self._stopping.is_set():
                        continue
                    dead = f"{socket.gethostname()}:{proc.pid}:{slot}"
                    # Its job (if any) goes back at once rather than after the timeout; the
                    # attempt counts, so a job that kills its worker does not run forever.
                    queue.release_workers(
                        db, [dead], f"worker {dead} exited ({proc.exitcode})", crashed=True
                    )
                    with self._lock:
                        if self._stopping.is_set():
                            break
                        if self.settings.max_jobs is None and not self.settings.exit_when_idle:
                            self._spawn(slot)
        finally:
            db.dispose()

    def alive(self) -> int:
        return sum(1 for p in self._procs.values() if p.is_alive())

    def join(self, timeout: float | None = None) -> None:
        deadline = None if timeout is None else time.monotonic() + timeout
        for proc in self._procs.values():
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            proc.join(left)

    def stop(self, grace_s: float = 20.0) -> list[int]:
        """Stop every worker; returns the ids of jobs put back in the queue."""
        with self._lock:
            self._stopping.set()
        for proc in self._procs.values():
            if proc.is_alive() and proc.pid is not None:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(proc.pid, signal.SIGTERM)
        self.join(grace_s)
        for proc in self._procs.values():
            if proc.is_alive():
                proc.kill()
                proc.join(5)
        if self._monitor is not None:
            self._monitor.join(timeout=5)
        db = open_database(self.url, migrate=False)
        try:
            return queue.release_workers(
                db, sorted(self._seen), "worker pool stopped; requeued", crashed=False
            )
        finally:
            db.dispose()
