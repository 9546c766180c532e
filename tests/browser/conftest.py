"""Browser tests: a real `drivelab serve` on a temporary database, driven by Chromium.

Fixtures (session-scoped, shared by every browser test, so the server and the browser start
once): `live_server` (.url, .token, .home, .scene_port, .port), `browser` (Playwright Chromium
at /usr/bin/chromium), `signed_in_context` (a browser context with a session cookie), and,
per test, `signed_in_page` (a page of that context whose console errors, uncaught
exceptions and failed requests fail the test; `page.watch.allow(422)` accepts an expected
refusal). `new_server(home, seed=..., workers=...)` starts another server when a test needs
one with other options.
"""

from __future__ import annotations

import contextlib
import os
import re
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

CHROMIUM = os.environ.get("DRIVELAB_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
REPO = Path(__file__).resolve().parents[2]
SERVE_SOURCE = REPO / "workers" / "cli" / "serve.py"
START_TIMEOUT_S = 90.0


def _free_port_pair() -> int:
    """A port P with P + 1 free as well (the scene server's default is the API port + 1)."""
    for _ in range(50):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        if port >= 65535:
            continue
        try:
            with socket.socket() as s2:
                s2.bind(("127.0.0.1", port + 1))
        except OSError:
            continue
        return port
    raise RuntimeError("no two neighbouring free ports on 127.0.0.1")


@dataclass
class LiveServer:
    url: str
    token: str
    home: Path
    port: int
    scene_port: int
    process: subprocess.Popen[bytes]
    log_path: Path

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.process.wait(timeout=20)
        # The server runs in a session of its own: whatever of it is left (an API process or
        # worker whose parent was killed, a server that did not stop in time) goes with it,
        # so that no orphan outlives the tests.
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.process.pid, signal.SIGKILL)
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.process.wait(timeout=10)


def new_server(home: Path, *, seed: bool = False, workers: int = 1) -> LiveServer:
    home.mkdir(parents=True, exist_ok=True)
    port = _free_port_pair()
    token = secrets.token_urlsafe(24)
    env = {
        **os.environ,
        "DRIVELAB_HOME": str(home),
        "DRIVELAB_ADMIN_TOKEN": token,
        "PYTHONUNBUFFERED": "1",
    }
    env.pop("DRIVELAB_DB_URL", None)
    args = [
        sys.executable, "-m", "workers.cli.main", "serve",
        "--host", "127.0.0.1", "--port", str(port),
        "--workers", str(workers), "--api-processes", "1",
        "--db", f"sqlite:///{home / 'drivelab.db'}",
    ]  # fmt: skip
    if not seed:
        args.append("--no-seed")
    if "--scene-port" in SERVE_SOURCE.read_text():
        args += ["--scene-port", str(port + 1)]
    log_path = home / "serve.log"
    log = log_path.open("wb")
    process = subprocess.Popen(
        args, cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
    )
    server = LiveServer(f"http://127.0.0.1:{port}", token, home, port, port + 1, process, log_path)
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise RuntimeError(f"drivelab serve exited ({process.returncode}):\n{server.log()}")
        try:
            with urllib.request.urlopen(f"{server.url}/api/health", timeout=2) as r:
                if r.status == 200:
                    return server
        except OSError:
            time.sleep(0.2)
    server.stop()
    raise RuntimeError(f"drivelab serve did not answer in {START_TIMEOUT_S} s:\n{server.log()}")


@pytest.fixture(scope="session")
def live_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    server = new_server(tmp_path_factory.mktemp("drivelab-home"))
    try:
        yield server
    finally:
        server.stop()


@pytest.fixture(scope="session")
def browser() -> Iterator[Any]:
    if not Path(CHROMIUM).exists() and shutil.which("chromium") is None:
        pytest.fail(f"Chromium is missing at {CHROMIUM}: run `make setup` (installs it with apt)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
        try:
            yield b
        finally:
            b.close()


@pytest.fixture(scope="session")
def signed_in_context(browser: Any, live_server: LiveServer) -> Iterator[Any]:
    context = browser.new_context(base_url=live_server.url, viewport={"width": 1280, "height": 860})
    r = context.request.post("/api/session", data={"token": live_server.token})
    assert r.status == 200, r.text()
    try:
        yield context
    finally:
        context.close()


@dataclass
class PageWatch:
    """What went wrong in a page: console errors, uncaught exceptions, failed requests."""

    problems: list[str] = field(default_factory=list)
    allowed_status: set[int] = field(default_factory=set)

    def allow(self, *statuses: int) -> None:
        self.allowed_status.update(statuses)

    def attach(self, page: Any) -> None:
        page.on("console", self._console)
        page.on("pageerror", lambda exc: self.problems.append(f"uncaught: {exc}"))
        page.on("requestfailed", self._failed)
        page.on("response", self._response)

    def _console(self, msg: Any) -> None:
        if msg.type != "error":
            return
        text = msg.text
        hit = re.search(r"status of (\d{3})", text)
        if hit and int(hit.group(1)) in self.allowed_status:
            return
        self.problems.append(f"console: {text} ({msg.location.get('url', '')})")

    def _failed(self, request: Any) -> None:
        failure = request.failure or ""
        if "ERR_ABORTED" in failure:
            return  # the page left while it was loading (or closed its event stream)
        self.problems.append(f"request failed: {request.method} {request.url} {failure}")

    def _response(self, response: Any) -> None:
        if response.status >= 400 and response.status not in self.allowed_status:
            self.problems.append(
                f"HTTP {response.status}: {response.request.method} {response.url}"
            )

    def check(self) -> None:
        assert not self.problems, "\n".join(self.problems)


def watched_page(context: Any) -> Any:
    page = context.new_page()
    page.watch = PageWatch()
    page.watch.attach(page)
    return page


@pytest.fixture
def signed_in_page(signed_in_context: Any) -> Iterator[Any]:
    page = watched_page(signed_in_context)
    try:
        yield page
        page.watch.check()
    finally:
        page.close()


SCREENSHOTS = Path(os.environ.get("DRIVELAB_SCREENSHOTS", str(REPO / "build" / "screenshots")))


def screenshot(page: Any, name: str, *, full_page: bool = True) -> Path:
    """Saved under build/screenshots/ (DRIVELAB_SCREENSHOTS elsewhere) for a person to look at."""
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    path = SCREENSHOTS / f"{name}.png"
    page.screenshot(path=str(path), full_page=full_page, timeout=120_000)
    return path
