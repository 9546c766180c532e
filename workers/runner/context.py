"""What a running job sees: progress and log reporting, the stop flag, owned transactions.

A heartbeat thread writes progress, the log tail and the heartbeat to the job row, and
reads back the cancel flag. Writes are batched: at most every `tick_s` while something
changed, and at least every `heartbeat_s` (so a live job is never mistaken for a dead one).
"""

from __future__ import annotations

import collections
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from sqlalchemy.orm import Session

from db import metrics, queue
from db.engine import Database


class JobLost(Exception):
    """The job is no longer ours (requeued after a missed heartbeat, or finished)."""


class JobStopped(Exception):
    """Raised by job code (via `ctx.check_stop()`) to stop early: cancel or shutdown."""


class JobContext:
    def __init__(
        self,
        db: Database,
        claimed: queue.Claimed,
        worker_id: str,
        *,
        shutdown: threading.Event | None = None,
        tick_s: float = 0.25,
        heartbeat_s: float = 2.0,
        hard_cancel_s: float = 15.0,
        on_hard_cancel: Callable[[JobContext], None] | None = None,
    ) -> None:
        self.db = db
        self.job_id = claimed.id
        self.kind = claimed.kind
        self.run_id = claimed.run_id
        self.attempt = claimed.attempts
        self.worker_id = worker_id
        self.shutdown = shutdown or threading.Event()
        self.tick_s = tick_s
        self.heartbeat_s = heartbeat_s
        self.hard_cancel_s = hard_cancel_s
        self.on_hard_cancel = on_hard_cancel
        self.cancel_requested = False
        self.lost = False
        self.finished = False  # the job marked itself succeeded inside its own transaction
        self._progress = 0.0
        self._message = ""
        self._log: collections.deque[str] = collections.deque(maxlen=400)
        self._dirty = True
        self._lock = threading.Lock()
        self._stop_beat = threading.Event()
        self._cancel_seen_at: float | None = None
        self._thread: threading.Thread | None = None

    # -- what job code calls ------------------------------------------------------------

    @property
    def artifact_dir(self) -> Path:
        return self.db.artifact_dir

    def progress(self, fraction: float, message: str = "") -> None:
        with self._lock:
            self._progress = float(fraction)
            if message:
                self._message = message
            self._dirty = True

    def log(self, line: str) -> None:
        with self._lock:
            self._log.append(f"{time.strftime('%H:%M:%S')} {line}")
            self._dirty = True

    def should_stop(self) -> bool:
        return self.cancel_requested or self.lost or self.shutdown.is_set()

    def check_stop(self) -> None:
        if self.should_stop():
            raise JobStopped("cancel requested" if self.cancel_requested else "worker stopping")

    def log_tail(self) -> str:
        with self._lock:
            return "\n".join(self._log)

    @contextmanager
    def transaction(self) -> Iterator[Session]:
        """A write transaction that commits only while this worker still owns the job.

        A worker that lost its job (it stalled past the timeout and another worker took it
        over) can therefore never write results twice.
        """
        with self.db.write() as s:
            if not queue.is_owned(s, self.job_id, self.worker_id):
                self.lost = True
                raise JobLost(f"job {self.job_id} is no longer owned by {self.worker_id}")
            yield s

    def succeed_in(self, session: Session, result: dict[str, Any]) -> None:
        """Mark the job succeeded in the same transaction as its results (all or nothing)."""
        queue.finish_in(
            session,
            self.job_id,
            self.worker_id,
            "succeeded",
            result=result,
            log_tail=self.log_tail(),
        )
        self.finished = True

    def record_metrics(self, step: int, values: dict[str, float]) -> int:
        """Store one update's scalars; a step seen before (a resumed run) is ignored."""
        if self.run_id is None:
            raise ValueError("this job has no run to record metrics for")
        with self.transaction() as s:
            return metrics.record(s, self.run_id, step, values, job_id=self.job_id)

    # -- heartbeat ------------------------------------------------------------------------

    def start(self) -> None:
        self._thread = threading.Thread(
            target=self._beat, name=f"heartbeat-{self.job_id}", daemon=True
        )
        self._thread.start()

    def stop(self) -> None:
        self._stop_beat.set()
        if self._thread is not None:
            self._thread.join(timeout=10)

    def _beat(self) -> None:
        last_write = 0.0
        while not self._stop_beat.wait(self.tick_s):
            now = time.monotonic()
            with self._lock:
                dirty = self._dirty
            if not dirty and now - last_write < self.heartbeat_s:
                continue
            try:
                self.beat_once(emit=dirty)
            except Exception:
                continue
            last_write = now
            if self.cancel_requested and self._cancel_seen_at is None:
                self._cancel_seen_at = now
            if (
                self._cancel_seen_at is not None
                and now - self._cancel_seen_at > self.hard_cancel_s
                and self.on_hard_cancel is not None
            ):
                # The job ignores should_stop(): the worker gives up on it the hard way.
                self.on_hard_cancel(self)
                return

    def beat_once(self, emit: bool = True) -> None:
        with self._lock:
            progress, message = self._progress, self._message
            tail = "\n".join(self._log)
            self._dirty = False
        reply = queue.heartbeat(
            self.db,
            self.job_id,
            self.worker_id,
            progress=progress,
            message=message,
            log_tail=tail,
            emit=emit,
        )
        if not reply.owned:
            self.lost = True
        if reply.cancel:
            self.cancel_requested = True
