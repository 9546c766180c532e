"""`drivelab serve` (and `drivelab run`, the main job): the API plus embedded workers."""

from __future__ import annotations

import argparse
import os
import sys
import time
from typing import Any

# Two: the API is bound by the interpreter under load, and two processes serve a poll storm
# faster than one (README, "Service": `python -m backend.bench --api-processes 1`).
DEFAULT_API_PROCESSES = min(2, os.cpu_count() or 1)


def _add_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8000, help="port (default 8000)")
    p.add_argument(
        "--workers", type=int, default=1, help="embedded job worker processes (default 1; 0: none)"
    )
    p.add_argument(
        "--api-processes",
        type=int,
        default=DEFAULT_API_PROCESSES,
        help=f"processes serving the API, one core each (default {DEFAULT_API_PROCESSES})",
    )
    p.add_argument(
        "--db", default=None, help="SQLAlchemy URL (default: DRIVELAB_DB_URL or ~/.drivelab)"
    )
    p.add_argument(
        "--scene-port",
        type=int,
        default=None,
        help="port of the 3D view (viser; default: the API port + 1; 0: no 3D view)",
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
            aliases=["run"],  # `make run`: the main job
            help="start the web service (the API and the pages of web/) with embedded "
            "workers; alias: run",
            description="Start the API and the web pages on http://HOST:PORT/ with N "
            "embedded job workers; on an empty database it first queues the synthetic demo "
            "experiment. Ctrl-C stops both; running jobs go back to the queue and resume later.",
        )
    )


def _serve(args: argparse.Namespace) -> int:
    from backend.app import create_app
    from backend.seed import seed
    from backend.server import APIProcesses, Server
    from backend.settings import Settings
    from db import default_url
    from workers.errors import UserError
    from workers.runner.local import WorkerPool

    if args.workers < 0:
        raise UserError("--workers must be 0 or more")
    if args.api_processes < 1:
        raise UserError("--api-processes must be 1 or more")
    if not 0 < args.port < 65536:
        raise UserError("--port must be between 1 and 65535")
    scene_port = args.port + 1 if args.scene_port is None else args.scene_port
    if not 0 <= scene_port < 65536 or scene_port == args.port:
        raise UserError("--scene-port must be between 1 and 65535 and not the API port (0: none)")
    url = args.db or default_url()
    settings = Settings(db_url=url)
    app = create_app(settings)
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
    scene = _start_scene(url, args.host, scene_port) if scene_port else None
    settings.scene_port = scene.port if scene is not None else None
    print(
        f"drivelab: serving on http://{args.host}:{args.port}/ (API docs /docs), "
        f"{args.api_processes} API process(es), {args.workers} worker(s); Ctrl-C stops",
        file=sys.stderr,
    )
    api = None
    try:
        if args.api_processes == 1:
            Server(app, host=args.host, port=args.port, log_level="warning").run()
        else:
            settings.admin_token = app.state.admin_token
            api = APIProcesses(settings, args.host, args.port, args.api_processes)
            api.start()
            _supervise(api)
    except KeyboardInterrupt:
        pass  # Ctrl-C: the shutdown below is the clean part
    except OSError as exc:
        raise UserError(f"cannot serve on {args.host}:{args.port}: {exc.strerror}") from None
    finally:
        if api is not None:
            api.stop()
        if scene is not None:
            scene.stop()
        if pool is not None:
            requeued = pool.stop()
            if requeued:
                print(f"drivelab: requeued jobs {requeued}", file=sys.stderr)
        print("drivelab: stopped", file=sys.stderr)
    return 0


def _start_scene(url: str, host: str, port: int) -> Any:
    """The viser 3D view in its own process; the service runs on without it if it fails."""
    from backend.scene.process import SceneProcess

    scene = SceneProcess(url, host, port)
    try:
        bound = scene.start()
    except OSError as exc:
        print(f"drivelab: no 3D view: {exc}", file=sys.stderr)
        return None
    print(f"drivelab: 3D view on http://{host}:{bound}/", file=sys.stderr)
    return scene


def _supervise(api: Any) -> None:
    """Wait for Ctrl-C or SIGTERM (also sent to the API processes, which stop on their own);
    restart an API process that died meanwhile."""
    import signal

    stop = False

    def on_signal(_sig: int, _frame: Any) -> None:
        nonlocal stop
        stop = True

    old = signal.signal(signal.SIGTERM, on_signal)
    try:
        while not stop:
            time.sleep(0.5)
            if not stop and api.restart_dead():
                print("drivelab: an API process exited; started a new one", file=sys.stderr)
    finally:
        signal.signal(signal.SIGTERM, old)
