"""`drivelab serve` (and `drivelab run`, the main job): the API plus embedded workers."""

from __future__ import annotations

import argparse
import sys
from typing import Any


def _add_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8000, help="port (default 8000)")
    p.add_argument(
        "--workers", type=int, default=1, help="embedded job worker processes (default 1; 0: none)"
    )
    p.add_argument(
        "--db", default=None, help="SQLAlchemy URL (default: DRIVELAB_DB_URL or ~/.drivelab)"
    )
    p.add_argument(
        "--no-seed",
        action="store_true",
        help="do not queue the demo experiment on an empty database",
    )
    p.set_defaults(func=_serve)


def register(subparsers: Any) -> None:
    _add_options(
        subparsers.add_parser(
            "serve",
            help="start the web service (API, dashboard) with embedded workers",
            description="Start the API on http://HOST:PORT/ with N embedded job workers. "
            "Ctrl-C stops both; running jobs go back to the queue and resume later.",
        )
    )
    _add_options(
        subparsers.add_parser(
            "run",
            help="the main job: `serve` with its defaults (what `make run` calls)",
            description="Same as `drivelab serve`.",
        )
    )


def _serve(args: argparse.Namespace) -> int:
    from backend.app import create_app
    from backend.seed import seed
    from backend.server import Server
    from backend.settings import Settings
    from db import default_url
    from workers.cli.main import CLIError
    from workers.runner.local import WorkerPool

    if args.workers < 0:
        raise CLIError("--workers must be 0 or more")
    if not 0 < args.port < 65536:
        raise CLIError("--port must be between 1 and 65535")
    url = args.db or default_url()
    app = create_app(Settings(db_url=url))
    db = app.state.db
    print(f"drivelab: database {url}", file=sys.stderr)
    if app.state.token_created:
        # Printed once, when it is made; afterwards it is only in the file.
        print(
            f"drivelab: admin token (saved in {db.data_dir / 'admin_token'}):\n"
            f"    {app.state.admin_token}",
            file=sys.stderr,
        )
    if not args.no_seed:
        seeded = seed(db)
        if seeded:
            print(
                "drivelab: empty database; queued the synthetic expert, its GP fit, a demo"
                f" training and its evaluation (jobs {seeded['demos']}-{seeded['evaluate']},"
                f" run {seeded['run']})",
                file=sys.stderr,
            )
    pool = WorkerPool(url, args.workers) if args.workers else None
    if pool is not None:
        pool.start()
    print(
        f"drivelab: serving on http://{args.host}:{args.port}/ (API docs /docs), "
        f"{args.workers} worker(s); Ctrl-C stops",
        file=sys.stderr,
    )
    try:
        Server(app, host=args.host, port=args.port, log_level="warning").run()
    except KeyboardInterrupt:
        pass  # uvicorn re-raises the Ctrl-C it handled; the shutdown below is the clean part
    finally:
        if pool is not None:
            requeued = pool.stop()
            if requeued:
                print(f"drivelab: requeued jobs {requeued}", file=sys.stderr)
        print("drivelab: stopped", file=sys.stderr)
    return 0
