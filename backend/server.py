"""Running the app: a uvicorn server whose shutdown also ends open SSE streams, in this
process, in a thread (tests), or in several processes on one socket (`drivelab serve`)."""

from __future__ import annotations

import gc
import multiprocessing as mp
import os
import signal
import socket
import threading
import time
from typing import Any

import uvicorn
from fastapi import FastAPI

from backend.settings import Settings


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
        # the process. Left to the collector, each full collection walks all of it: pauses
        # that every request in flight waits out, the largest part of the benchmark's p99
        # then (README, "Service"). Frozen, a collection sees only new objects.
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


def listen_socket(host: str, port: int) -> socket.socket:
    """A listening TCP socket that several server processes can accept from."""
    sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind((host, port))
    sock.listen(2048)
    sock.set_inheritable(True)
    return sock


def _api_process(settings: Settings, sock: socket.socket, parent: int) -> None:
    from backend.app import create_app

    server = Server(create_app(settings), log_level="warning")

    def watch() -> None:
        # Never outlive the process that started it (killed, it cannot stop us itself).
        while not server.should_exit:
            if os.getppid() != parent:
                server.stop()
            time.sleep(0.5)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()
    server.run(sockets=[sock])


class APIProcesses:
    """The app served by `n` processes from one listening socket.

    One Python process is one core: under load the API is bound by the interpreter (routing,
    validation, encoding), not by the database. The kernel gives each new connection to
    whichever process accepts it first. Each process keeps its own response cache and
    follows the database on its own (live updates poll it), so they need no coordination.
    The caller has made the database and the token: the processes neither migrate nor seed.
    """

    def __init__(self, settings: Settings, host: str, port: int, n: int) -> None:
        if n < 1:
            raise ValueError("API processes must be 1 or more")
        self.settings = settings.model_copy(update={"migrate": False})
        self.host, self.port, self.n = host, port, n
        self._ctx = mp.get_context("spawn")
        self._sock: socket.socket | None = None
        self._procs: list[Any] = []

    def start(self) -> None:
        self._sock = listen_socket(self.host, self.port)
        self._procs = [self._spawn() for _ in range(self.n)]

    def _spawn(self) -> Any:
        proc = self._ctx.Process(
            target=_api_process,
            args=(self.settings, self._sock, os.getpid()),
            name="drivelab-api",
            daemon=False,
        )
        # Born with SIGINT blocked, which it keeps: a Ctrl-C reaches the whole process
        # group, and one that caught a process still importing printed a traceback. The
        # parent stops its API processes with SIGTERM instead.
        old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            proc.start()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)
        return proc

    def restart_dead(self) -> int:
        """Start a new process for each that exited; returns how many."""
        dead = [i for i, p in enumerate(self._procs) if not p.is_alive()]
        for i in dead:
            self._procs[i] = self._spawn()
        return len(dead)

    def stop(self, timeout_s: float = 15.0) -> None:
        for p in self._procs:
            if p.is_alive():
                p.terminate()  # SIGTERM: a graceful shutdown that also ends SSE streams
        deadline = time.monotonic() + timeout_s
        for p in self._procs:
            p.join(max(0.1, deadline - time.monotonic()))
            if p.is_alive():
                p.kill()
                p.join(5)
        if self._sock is not None:
            self._sock.close()
            self._sock = None
