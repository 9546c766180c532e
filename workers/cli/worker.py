"""`drivelab worker`: run queued jobs, in local processes or on a Ray cluster."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from typing import Any


def register(subparsers: Any) -> None:
    p: argparse.ArgumentParser = subparsers.add_parser(
        "worker",
        help="run queued jobs (local processes, or Ray tasks with --ray)",
        description="Claim queued jobs from the database and run them until Ctrl-C.",
    )
    p.add_argument("-n", "--workers", type=int, default=1, help="parallel jobs (default 1)")
    p.add_argument(
        "--ray",
        metavar="ADDRESS",
        default=None,
        help="run jobs as Ray tasks on this cluster ('auto', or host:port of its head)",
    )
    p.add_argument(
        "--db", default=None, help="SQLAlchemy URL (default: DRIVELAB_DB_URL or ~/.drivelab)"
    )
    p.add_argument(
        "--exit-when-idle",
        action="store_true",
        help="stop once nothing is queued (batch use)",
    )
    p.add_argument(
        "--stale-after", type=float, default=30.0, help="requeue jobs silent this long (s)"
    )
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from db import default_url, open_database
    from workers.errors import UserError
    from workers.runner.local import WorkerPool, WorkerSettings

    if args.workers < 1:
        raise UserError("--workers must be at least 1")
    url = args.db or default_url()
    open_database(url).dispose()  # migrate once here, not in every worker
    settings = WorkerSettings(stale_after_s=args.stale_after, exit_when_idle=args.exit_when_idle)

    stop = threading.Event()

    def _on_signal(_sig: int, _frame: Any) -> None:
        stop.set()

    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)

    if args.ray:
        from workers.runner.ray_runner import run_ray

        n = run_ray(url, args.ray, parallel=args.workers, stop=stop, settings=settings)
        print(f"ray worker: {n} jobs run", file=sys.stderr)
        return 0

    pool = WorkerPool(url, args.workers, settings)
    pool.start()
    print(f"drivelab worker: {args.workers} process(es) on {url}; Ctrl-C stops", file=sys.stderr)
    while not stop.wait(0.5):
        if settings.exit_when_idle and pool.alive() == 0:
            break
    requeued = pool.stop()
    if requeued:
        print(f"requeued jobs {requeued}", file=sys.stderr)
    return 0
