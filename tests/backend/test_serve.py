"""`drivelab serve` as a user runs it: seeding, Ctrl-C, and a kill in the middle of writes."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from backend.server import free_port
from tests.runner.helpers import wait_for

REPO = Path(__file__).resolve().parents[2]


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


class Serve:
    def __init__(self, home: Path, *args: str) -> None:
        self.home = home
        self.port = free_port()
        env = {**os.environ, "DRIVELAB_HOME": str(home)}
        env.pop("DRIVELAB_DB_URL", None)
        env.pop("DRIVELAB_ADMIN_TOKEN", None)
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "workers.cli.main", "serve", "--port", str(self.port), *args],
            cwd=REPO,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            start_new_session=True,  # its own process group, like a terminal's foreground job
            # A terminal's job takes Ctrl-C even where these tests run in the background (a
            # shell's `&` leaves SIGINT ignored, and that is inherited through exec).
            preexec_fn=_default_sigint,
        )
        self.url = f"http://127.0.0.1:{self.port}"

        def up() -> bool:
            try:
                return httpx.get(f"{self.url}/api/health", timeout=1).status_code == 200
            except httpx.HTTPError:
                assert self.proc.poll() is None, self.output()
                return False

        wait_for(up, timeout=60, every=0.1)
        token = (home / "admin_token").read_text().strip()
        self.client = httpx.Client(
            base_url=self.url, headers={"Authorization": f"Bearer {token}"}, timeout=10
        )

    def output(self) -> str:
        if self.proc.poll() is None:
            return ""
        assert self.proc.stdout is not None
        return self.proc.stdout.read()

    def signal_group(self, sig: int) -> None:
        os.killpg(self.proc.pid, sig)

    def close(self) -> None:
        self.client.close()
        if self.proc.poll() is None:
            self.signal_group(signal.SIGKILL)
        self.proc.wait(30)


@pytest.fixture
def home(tmp_path: Path) -> Iterator[Path]:
    yield tmp_path / "home"


def _db_rows(home: Path, sql: str) -> list[tuple]:
    con = sqlite3.connect(home / "drivelab.db")
    try:
        return con.execute(sql).fetchall()
    finally:
        con.close()


def test_first_start_seeds_and_ctrl_c_leaves_no_job_running(home: Path) -> None:
    srv = Serve(home, "--workers", "1")
    try:
        kinds = [j["kind"] for j in srv.client.get("/api/jobs").json()["items"]]
        # The demo chain (other seeds, such as the Turing test's, may queue more).
        assert {"demos", "evaluate", "gp-fit", "train"} <= set(kinds)
        runs = srv.client.get("/api/runs").json()["items"]
        assert "demo-ppo" in [r["name"] for r in runs]
        seeded = len(kinds)

        def demos_running() -> bool:
            jobs = srv.client.get("/api/jobs", params={"kind": "demos"}).json()["items"]
            return jobs[0]["status"] == "running" and jobs[0]["progress"] > 0

        wait_for(demos_running, timeout=90, every=0.2)
        srv.signal_group(signal.SIGINT)  # what Ctrl-C in the terminal does
        code = srv.proc.wait(60)
        first_output = srv.output()
        assert code == 0, first_output
    finally:
        srv.close()
    assert "admin token" in first_output and "stopped" in first_output
    assert "Traceback" not in first_output, first_output
    statuses = _db_rows(home, "SELECT kind, status, attempts FROM jobs ORDER BY id")
    assert [k for k, _, _ in statuses[:4]] == ["demos", "gp-fit", "train", "evaluate"]
    # Nothing left running, and the job that was running did not use up an attempt.
    assert {(st, n) for _, st, n in statuses} == {("queued", 0)}
    # A second start does not seed again and does not print the token again; SIGTERM (what
    # a service manager sends) stops it as cleanly as Ctrl-C.
    srv = Serve(home, "--workers", "0")
    try:
        assert srv.client.get("/api/jobs").json()["total"] == seeded
        srv.signal_group(signal.SIGTERM)
        assert srv.proc.wait(60) == 0
        out = srv.output()
        assert "admin token" not in out and "stopped" in out and "Traceback" not in out, out
    finally:
        srv.close()


def test_killed_server_keeps_every_acknowledged_write(home: Path) -> None:
    srv = Serve(home, "--workers", "0", "--no-seed")
    acked: list[str] = []
    stop = threading.Event()

    def write(prefix: str) -> None:
        n = 0
        while not stop.is_set():
            name = f"{prefix}-{n}"
            try:
                r = srv.client.post(
                    "/api/experiments", json={"name": name, "description": "x" * 500}
                )
            except httpx.HTTPError:
                return  # the server is gone
            if r.status_code == 201:
                acked.append(name)
            n += 1

    threads = [threading.Thread(target=write, args=(f"w{i}",)) for i in range(4)]
    for t in threads:
        t.start()
    try:
        wait_for(lambda: len(acked) > 200, timeout=60, every=0.05)
        srv.signal_group(signal.SIGKILL)  # mid-write, no chance to flush anything
        srv.proc.wait(10)
    finally:
        stop.set()
        for t in threads:
            t.join(30)
        srv.close()
    assert _db_rows(home, "PRAGMA integrity_check") == [("ok",)]
    stored = {name for (name,) in _db_rows(home, "SELECT name FROM experiments")}
    missing = set(acked) - stored
    assert not missing, f"{len(missing)} acknowledged writes lost"
    # And the database opens and migrates as usual afterwards.
    time.sleep(0.1)
    srv = Serve(home, "--workers", "0", "--no-seed")
    try:
        assert srv.client.get("/api/experiments").json()["total"] == len(stored)
    finally:
        srv.signal_group(signal.SIGINT)
        srv.close()


def _api_children(parent: int) -> list[int]:
    """The API processes `drivelab serve` spawned (not its resource tracker or workers)."""
    pids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            ppid = int(stat.read_text().rsplit(")", 1)[1].split()[1])
            cmd = (stat.parent / "cmdline").read_bytes().replace(b"\0", b" ")
        except (OSError, IndexError, ValueError):
            continue
        if ppid == parent and b"spawn_main" in cmd and b"resource_tracker" not in cmd:
            pids.append(int(stat.parent.name))
    return pids


def test_several_api_processes_share_the_port_and_one_that_dies_is_replaced(
    home: Path,
) -> None:
    # No scene server: its process would be one more child.
    srv = Serve(home, "--workers", "0", "--no-seed", "--api-processes", "2", "--scene-port", "0")
    try:
        wait_for(lambda: len(_api_children(srv.proc.pid)) == 2, timeout=30, every=0.1)
        # Fresh connections (each may land on either process) all get answers.
        for _ in range(20):
            with httpx.Client(base_url=srv.url, headers=srv.client.headers) as c:
                assert c.get("/api/runs").status_code == 200
        victim = _api_children(srv.proc.pid)[0]
        os.kill(victim, signal.SIGKILL)
        wait_for(
            lambda: (
                len(_api_children(srv.proc.pid)) == 2 and victim not in _api_children(srv.proc.pid)
            ),
            timeout=30,
            every=0.1,
        )
        wait_for(lambda: srv.client.get("/api/health").status_code == 200, timeout=30)
        srv.signal_group(signal.SIGINT)
        assert srv.proc.wait(60) == 0
        out = srv.output()
    finally:
        srv.close()
    assert "2 API process(es)" in out and "started a new one" in out and "stopped" in out
    assert "Traceback" not in out, out
