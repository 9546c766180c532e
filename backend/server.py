"""Running the app: a uvicorn server whose shutdown also ends open SSE streams."""

from __future__ import annotations

import gc
import socket
import threading
import time
from typing import Any

import uvicorn
from fastapi import FastAPI


class Server(uvicorn.Server):
    """uvicorn waits for open connections before it shuts down; SSE streams never end on
    their own, so the signal handler tells them to stop first."""

    def __init__(self, app: FastAPI, host: str = "127.0.0.1", port: int = 8000, **kw: Any) -> None:
        self.app = app
        config = uvicorn.Config(
            app,
            host=host,
            port=port,
            log_level=kw.pop("log_level", "warning"),
            timeout_graceful_shutdown=kw.pop("timeout_graceful_shutdown", 5),
            lifespan="on",
            **kw,
        )
        super().__init__(config)

    async def startup(self, sockets: Any = None) -> None:
        await super().startup(sockets=sockets)
        # Everything loaded so far (the app, SQLAlchemy, pydantic, numpy) lives as long as
        # the process. Left to the collector, each full collection walks all of it: 50-110
        # ms pauses (measured) that every request in flight waits out, the whole p99 of
        # `python -m backend.bench`. Frozen, a full collection sees only new objects.
        # Only when the server owns the process: a server in a thread (tests) would freeze
        # its host's objects, whose cycles would then never be collected.
        if threading.current_thread() is threading.main_thread():
            gc.collect()
            gc.freeze()

    async def shutdown(self, sockets: Any = None) -> None:
        await super().shutdown(sockets=sockets)
        # uvicorn raises the signal it handled once more after its shutdown, from inside the
        # event loop: a Ctrl-C then cancels the lifespan task and logs a traceback, and a
        # SIGTERM kills the process before `drivelab serve` has stopped its workers. The
        # shutdown is done here, so the signal has been answered.
        self._captured_signals.clear()

    def handle_exit(self, sig: int, frame: Any) -> None:
        self.app.state.stopping.set()
        super().handle_exit(sig, frame)

    def stop(self) -> None:
        self.app.state.stopping.set()
        self.should_exit = True


def free_port(host: str = "127.0.0.1") -> int:
    with socket.socket() as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


class ThreadedServer:
    """The app on a free loopback port in a background thread (tests, the benchmark)."""

    def __init__(self, app: FastAPI, host: str = "127.0.0.1", port: int | None = None) -> None:
        self.host = host
        self.port = port or free_port(host)
        self.server = Server(app, host=host, port=self.port)
        # uvicorn only installs signal handlers in the main thread; this one is stopped by stop().
        self.thread = threading.Thread(target=self.server.run, name="api-server", daemon=True)

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}"

    def __enter__(self) -> ThreadedServer:
        self.thread.start()
        deadline = time.monotonic() + 30
        while not self.server.started:
            if time.monotonic() > deadline or not self.thread.is_alive():
                raise RuntimeError("the API server did not start")
            time.sleep(0.02)
        return self

    def __exit__(self, *exc: object) -> None:
        self.server.stop()
        self.thread.join(timeout=15)
