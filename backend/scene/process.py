"""The scene server as a child process of `drivelab serve`: it never shares the API's
interpreter (viser's threads and the scene's numpy work would take its GIL)."""

from __future__ import annotations

import multiprocessing as mp
import queue
import socket
from typing import Any

START_TIMEOUT_S = 60.0


class SceneProcess:
    def __init__(self, db_url: str, host: str, port: int) -> None:
        self.db_url, self.host, self.port = db_url, host, port
        self._proc: Any = None

    def start(self) -> int:
        """Start it on `port` (refused at once when the port is taken) without waiting for it
        to come up: its imports take seconds, and the API need not wait for them."""
        from backend.scene.server import serve

        with socket.socket() as probe:
            probe.bind((self.host, self.port))  # OSError when busy: viser would move on
            self.port = probe.getsockname()[1] if self.port == 0 else self.port
        ctx = mp.get_context("spawn")
        self._ready = ctx.Queue()
        self._proc = ctx.Process(
            target=serve,
            args=(self.db_url, self.host, self.port, self._ready),
            name="drivelab-scene",
            daemon=True,
        )
        self._proc.start()
        return self.port

    def wait_ready(self, timeout_s: float = START_TIMEOUT_S) -> int:
        """The port it bound, once it listens."""
        try:
            return int(self._ready.get(timeout=timeout_s))
        except queue.Empty:
            raise OSError(f"the scene server did not start in {timeout_s:.0f} s") from None

    def alive(self) -> bool:
        return self._proc is not None and self._proc.is_alive()

    def stop(self, timeout_s: float = 10.0) -> None:
        if self._proc is None:
            return
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join(timeout_s)
            if self._proc.is_alive():
                self._proc.kill()
                self._proc.join(5.0)
        self._proc = None
