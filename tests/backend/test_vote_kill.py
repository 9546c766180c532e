"""Killing the server while voters vote loses no acknowledged vote (a real `drivelab serve`,
SIGKILL mid-stream, then the database is read and the server started again)."""

from __future__ import annotations

import hashlib
import signal
import threading
import time
from pathlib import Path

import httpx
import pytest
from sqlalchemy import text

from backend.studies.bench import free_port, make_study, start_server
from db import open_database

VOTERS = 12


@pytest.mark.slow
def test_killing_the_server_loses_no_acknowledged_vote(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'drivelab.db'}"
    slug = make_study(url, 200, 4096)
    env = {"DRIVELAB_VOTE_PER_ADDRESS_PER_MIN": "0", "DRIVELAB_VOTERS_PER_ADDRESS_PER_MIN": "0",
           "DRIVELAB_VOTE_PER_VOTER_PER_MIN": "0"}  # fmt: skip
    port = free_port()
    proc = start_server(tmp_path, port, 1, env)
    base = f"http://127.0.0.1:{port}/vote/{slug}"
    acked: list[tuple[str, str]] = []  # (voter token, item)
    lock = threading.Lock()
    stop = threading.Event()

    def voter() -> None:
        with httpx.Client(base_url=base, timeout=10) as c:
            try:
                c.post("/api/start", json={})
                token = c.cookies.get("drivelab_voter")
                while not stop.is_set():
                    item = c.get("/api/next").json()["item"]
                    if item is None:
                        return
                    r = c.post("/api/votes", json={"item": item, "answer": "computer"})
                    if r.status_code == 200 and r.json()["stored"]:
                        with lock:
                            acked.append((token, item))
            except (httpx.HTTPError, ValueError):
                return  # the server died under us: whatever was not answered is not counted

    threads = [threading.Thread(target=voter) for _ in range(VOTERS)]
    for t in threads:
        t.start()
    deadline = time.monotonic() + 60
    while len(acked) < 60 and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    stop.set()
    for t in threads:
        t.join(timeout=30)
    assert len(acked) >= 60
    db = open_database(url)
    try:
        with db.engine.connect() as c:
            rows = c.execute(
                text(
                    "SELECT v.token_hash, i.public_id FROM study_votes s"
                    " JOIN study_voters v ON v.id = s.voter_id"
                    " JOIN study_items i ON i.id = s.item_id"
                )
            ).all()
            assert c.execute(text("PRAGMA integrity_check")).scalar() == "ok"
    finally:
        db.dispose()
    stored = {(h, item) for h, item in rows}
    lost = [(t, i) for t, i in acked if (hashlib.sha256(t.encode()).hexdigest(), i) not in stored]
    assert not lost, f"{len(lost)} of {len(acked)} acknowledged votes lost"
    # And the server starts again on the same database, votes intact.
    proc = start_server(tmp_path, free_port(), 1, env)
    proc.terminate()
    proc.wait(timeout=30)
