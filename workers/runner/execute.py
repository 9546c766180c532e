"""Run one claimed job to a terminal state; shared by local workers and Ray tasks."""

from __future__ import annotations

import contextlib
import threading
import traceback
from collections.abc import Callable

from pydantic import ValidationError

from db import queue
from db.engine import Database
from workers.jobs import JobKind
from workers.runner.context import JobContext, JobLost, JobStopped


def execute(
    db: Database,
    claimed: queue.Claimed,
    worker_id: str,
    kinds: dict[str, JobKind],
    *,
    shutdown: threading.Event | None = None,
    tick_s: float = 0.25,
    heartbeat_s: float = 2.0,
    hard_cancel_s: float = 15.0,
    on_hard_cancel: Callable[[JobContext], None] | None = None,
) -> str:
    """Returns what became of the job: succeeded, failed, cancelled, requeued or lost."""
    kind = kinds.get(claimed.kind)
    if kind is None:
        queue.finish(
            db, claimed.id, worker_id, "failed", error=f"unknown job kind {claimed.kind!r}"
        )
        return "failed"
    try:
        params = kind.params.model_validate(claimed.params)
    except ValidationError as exc:
        queue.finish(db, claimed.id, worker_id, "failed", error=f"invalid parameters: {exc}")
        return "failed"

    ctx = JobContext(
        db,
        claimed,
        worker_id,
        shutdown=shutdown,
        tick_s=tick_s,
        heartbeat_s=heartbeat_s,
        hard_cancel_s=hard_cancel_s,
        on_hard_cancel=on_hard_cancel,
    )
    # A task that starts late (a Ray task waiting for a worker process) may find its job
    # requeued and taken over meanwhile: then it must not run the work a second time.
    ctx.beat_once(emit=False)
    if ctx.lost:
        return "lost"
    ctx.log(f"attempt {claimed.attempts} on {worker_id}")
    ctx.start()
    error = ""
    stopped = False
    result: dict | None = None
    try:
        result = kind.run(params, ctx) or {}
    except (JobStopped, JobLost):
        # Job code raises JobStopped when it stopped early; a normal return means done.
        stopped = True
    except Exception:
        error = traceback.format_exc()
        ctx.log(error.strip().splitlines()[-1])
    finally:
        ctx.stop()

    if ctx.finished:
        return "succeeded"
    if not stopped and not error:
        ok = queue.finish(
            db, claimed.id, worker_id, "succeeded", result=result, log_tail=ctx.log_tail()
        )
        return "succeeded" if ok else "lost"
    # Pick up a cancel flag set since the last heartbeat before deciding.
    with contextlib.suppress(Exception):
        ctx.beat_once(emit=False)
    if ctx.lost:
        return "lost"
    tail = ctx.log_tail()
    if ctx.cancel_requested:
        queue.finish(db, claimed.id, worker_id, "cancelled", error="cancelled", log_tail=tail)
        return "cancelled"
    if error:
        queue.finish(db, claimed.id, worker_id, "failed", error=error, log_tail=tail)
        return "failed"
    # Stopped for a shutdown: the job goes back to the queue and resumes later.
    queue.release(db, claimed.id, worker_id, "worker stopped; requeued", log_tail=tail)
    return "requeued"
