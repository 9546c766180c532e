"""Ray workers: the same jobs as Ray tasks on an existing cluster.

This process is the driver: it claims jobs from the database (still the single source of
truth) and submits each as a task; the task runs the very same `execute` as a local worker,
heartbeating and writing its results to the database itself. The database URL must
therefore reach the cluster's nodes (SQLite only works when the cluster is this machine;
use a server database for a real cluster). A task that dies with its node or worker gets
its job requeued at once, without waiting for the heartbeat timeout.
"""

from __future__ import annotations

import os
import socket
import threading
import time
from typing import Any

from db import open_database, queue
from workers.runner.local import WorkerSettings

# Environment that tasks need to see the same database and job kinds as the driver.
FORWARDED_ENV = ("DRIVELAB_DB_URL", "DRIVELAB_HOME", "DRIVELAB_JOB_MODULES", "PYTHONPATH")


def _task(url: str, claimed: dict[str, Any], worker_id: str, settings: WorkerSettings) -> str:
    from workers.jobs import load_kinds
    from workers.runner.execute import execute
    from workers.runner.local import _hard_cancel

    db = open_database(url, migrate=False)
    try:
        return execute(
            db,
            queue.Claimed(**claimed),
            worker_id,
            load_kinds(),
            tick_s=settings.tick_s,
            heartbeat_s=settings.heartbeat_s,
            hard_cancel_s=settings.hard_cancel_s,
            on_hard_cancel=_hard_cancel,
        )
    finally:
        db.dispose()


def run_ray(
    url: str,
    address: str,
    parallel: int = 1,
    stop: threading.Event | None = None,
    settings: WorkerSettings | None = None,
) -> int:
    """Run jobs on the Ray cluster at `address` until `stop` is set; returns jobs finished."""
    import ray
    from ray.exceptions import RayError

    from workers.jobs import load_kinds

    stop = stop or threading.Event()
    settings = settings or WorkerSettings()
    env = {k: os.environ[k] for k in FORWARDED_ENV if k in os.environ}
    ray.init(
        address=address,
        ignore_reinit_error=True,
        logging_level="WARNING",
        log_to_driver=False,
        runtime_env={"env_vars": env} if env else None,
    )
    task = ray.remote(num_cpus=1, max_retries=0)(_task)
    kinds = list(load_kinds())
    db = open_database(url, migrate=False)
    base = f"ray:{socket.gethostname()}:{os.getpid()}"
    inflight: dict[Any, tuple[int, str]] = {}
    done = 0
    serial = 0
    last_sweep = 0.0
    try:
        while not stop.is_set():
            now = time.monotonic()
            if now - last_sweep > max(settings.heartbeat_s, 1.0):
                # The driver holds every in-flight task: it heartbeats their jobs itself, so
                # a task still waiting for a Ray worker process is not taken for dead.
                for job_id, worker_id in inflight.values():
                    queue.heartbeat(db, job_id, worker_id)
                queue.requeue_stale(db, settings.stale_after_s)
                last_sweep = now
            while len(inflight) < parallel:
                serial += 1
                worker_id = f"{base}:{serial}"
                claimed = queue.claim(db, worker_id, kinds=kinds)
                if claimed is None:
                    break
                ref = task.remote(url, claimed.__dict__, worker_id, settings)
                inflight[ref] = (claimed.id, worker_id)
            if not inflight:
                if settings.exit_when_idle:
                    break
                stop.wait(settings.poll_s)
                continue
            ready, _ = ray.wait(list(inflight), num_returns=1, timeout=settings.poll_s)
            for ref in ready:
                job_id, worker_id = inflight.pop(ref)
                try:
                    ray.get(ref)
                except RayError as exc:
                    queue.requeue_lost(
                        db, job_id, worker_id, f"ray task failed: {type(exc).__name__}"
                    )
                done += 1
                if settings.max_jobs is not None and done >= settings.max_jobs:
                    stop.set()
    finally:
        for ref in inflight:
            ray.cancel(ref, force=True)
        # Whatever was still running goes back to the queue, without using an attempt.
        queue.release_workers(
            db, [w for _, w in inflight.values()], "ray worker stopped; requeued", crashed=False
        )
        db.dispose()
        ray.shutdown()
    return done
