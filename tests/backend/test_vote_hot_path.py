"""The voter's hot path (README, "Turing test", "Load"): the voting side is matched before
every other route, a clip is served from memory with the same headers for both truths, a
vote is written on the event loop while the write lock is free and waits for it in a worker
thread while it is taken, and the vote writer's checkpoints run in a thread of their own.

No wall-clock assertions: these check the structure that made a vote round cost half the
server CPU it did before, and removed the thread hop that was most of a vote's tail."""

from __future__ import annotations

import sqlite3
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import httpx
import pytest
from fastapi.testclient import TestClient
from starlette.routing import Mount

from backend.app import create_app
from backend.routes import vote as vote_routes
from backend.server import ThreadedServer
from backend.settings import Settings
from backend.studies import bench, voting
from backend.studies.limits import Limiter, VoteLimits
from backend.studies.voting import VoteStore
from db import open_database

TOKEN = "hot-path-token-0123456789abcdef"
ITEMS = 8
LOCK_HELD_S = 1.0  # how long another connection holds SQLite's write lock


def _app(url: str) -> Any:
    app = create_app(Settings(db_url=url, admin_token=TOKEN))
    app.state.vote_limits = VoteLimits(Limiter(0), Limiter(0), Limiter(0))
    return app


def _truths(url: str) -> dict[str, str]:
    """Clip public id -> truth, read straight from the database."""
    con = sqlite3.connect(url.removeprefix("sqlite:///"))
    try:
        return dict(con.execute("SELECT public_id, truth FROM study_clips").fetchall())
    finally:
        con.close()


def test_the_voting_side_is_mounted_before_every_other_route(tmp_path: Path) -> None:
    app = _app(f"sqlite:///{tmp_path / 'drivelab.db'}")
    first = app.router.routes[0]
    assert isinstance(first, Mount) and first.path == vote_routes.PREFIX
    assert first.app is vote_routes.router
    # Nothing else of the app is under the prefix, so the order changes no answer.
    rest = [getattr(r, "path", "") for r in app.router.routes[1:]]
    assert not [p for p in rest if p.startswith(vote_routes.PREFIX + "/")]


def test_clips_come_from_memory_with_the_same_headers_for_both_truths(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'drivelab.db'}"
    slug = bench.make_study(url, ITEMS, 512)
    truths = _truths(url)
    assert set(truths.values()) == {"agent", "synthetic"}
    app = _app(url)
    with TestClient(app) as c:
        c.post(f"/vote/{slug}/api/start", json={})
        first = {clip: c.get(f"/vote/{slug}/api/clips/{clip}") for clip in truths}
        # Gone from the database, the clips are still served, byte for byte: from memory.
        con = sqlite3.connect(url.removeprefix("sqlite:///"))
        con.execute("PRAGMA foreign_keys=OFF")
        con.execute("UPDATE study_clips SET payload = x'00', etag = 'changed'")
        con.commit()
        con.close()
        again = {clip: c.get(f"/vote/{slug}/api/clips/{clip}") for clip in truths}
        for clip, r in first.items():
            assert r.status_code == again[clip].status_code == 200
            assert r.content == again[clip].content and r.headers == again[clip].headers
        # The same header names and values for every clip of both truths, but the ETag's.
        shapes = {
            truths[clip]: {tuple(sorted((k, v) for k, v in r.headers.items() if k != "etag"))}
            for clip, r in first.items()
        }
        assert shapes["agent"] == shapes["synthetic"] and len(shapes["agent"]) == 1
        assert len({len(r.content) for r in first.values()}) == 1
        # A browser's revalidation: 304 for both truths, with the same headers.
        not_modified = {
            truths[clip]: c.get(
                f"/vote/{slug}/api/clips/{clip}", headers={"If-None-Match": r.headers["etag"]}
            )
            for clip, r in first.items()
        }
        assert {r.status_code for r in not_modified.values()} == {304}
        assert len({tuple(sorted(r.headers.keys())) for r in not_modified.values()}) == 1


@contextmanager
def _sqlite_write_lock(url: str, held: threading.Event, release: threading.Event) -> Iterator[None]:
    """Another connection (another process, in effect) holds SQLite's write lock."""

    def hold() -> None:
        con = sqlite3.connect(url.removeprefix("sqlite:///"), isolation_level=None)
        con.execute("BEGIN IMMEDIATE")
        held.set()
        release.wait(30)
        con.execute("COMMIT")
        con.close()

    t = threading.Thread(target=hold)
    t.start()
    try:
        yield
    finally:
        release.set()
        t.join(30)


def test_a_vote_writes_on_the_loop_and_waits_for_a_taken_lock_in_a_thread(
    tmp_path: Path,
) -> None:
    url = f"sqlite:///{tmp_path / 'drivelab.db'}"
    slug = bench.make_study(url, ITEMS, 64)
    app = _app(url)
    writers: list[str] = []  # the thread each write transaction ran in
    with ThreadedServer(app) as server:
        base = f"{server.url}/vote/{slug}"
        with httpx.Client(base_url=base, timeout=30) as a, httpx.Client(base_url=base) as b:
            for c in (a, b):
                assert c.post("/api/start", json={}).status_code == 200
            votes: VoteStore = app.state.vote_store
            real = votes._transaction

            @contextmanager
            def recording(wait: bool = True) -> Iterator[Any]:
                writers.append(threading.current_thread().name)
                with real(wait) as one:
                    yield one

            votes._transaction = recording  # type: ignore[method-assign]
            item = a.get("/api/next").json()["item"]
            r = a.post("/api/votes", json={"item": item, "answer": "person"})
            assert r.status_code == 200 and r.json()["stored"]
            assert writers == ["api-server"]  # the server's event loop: no hop
            writers.clear()

            held, release = threading.Event(), threading.Event()
            answered: list[httpx.Response] = []
            with _sqlite_write_lock(url, held, release):
                assert held.wait(30)
                item = a.get("/api/next").json()["item"]
                voter = threading.Thread(
                    target=lambda: answered.append(
                        a.post("/api/votes", json={"item": item, "answer": "computer"})
                    )
                )
                voter.start()
                # While that vote waits for the lock, the loop still answers the others.
                for _ in range(3):
                    assert b.get("/api/next").status_code == 200
                voter.join(LOCK_HELD_S)
                assert not answered  # not before the lock is free
            voter.join(30)
            assert answered and answered[0].status_code == 200 and answered[0].json()["stored"]
            # The loop's try found SQLite's lock taken; the write was done in a worker thread.
            assert writers[0] == "api-server" and len(writers) == 2
            assert writers[1] != "api-server"
            assert a.get("/api/next").json()["done"] == 2
    db = open_database(url)
    try:
        with db.engine.connect() as c:
            assert c.exec_driver_sql("SELECT count(*) FROM study_votes").scalar() == 2
    finally:
        db.dispose()


def test_checkpoints_run_in_their_own_thread_and_no_vote_waits_for_one(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    url = f"sqlite:///{tmp_path / 'drivelab.db'}"
    slug = bench.make_study(url, ITEMS, 64)
    monkeypatch.setattr(voting, "CHECKPOINT_EVERY_COMMITS", 3)
    db = open_database(url)
    try:
        store = VoteStore(db)
        study = store.study(slug)
        voter, _ = store.new_voter(study, "127.0.0.1")
        ran: list[str] = []  # the threads that checkpointed
        let_go, done = threading.Event(), threading.Event()
        real = store._checkpoint

        def held_back() -> None:
            ran.append(threading.current_thread().name)
            let_go.wait(30)
            real()
            done.set()

        store._checkpoint = held_back  # type: ignore[method-assign]
        for item in list(store.items(study).values())[:2]:
            assert store.vote(study, voter, item.public_id, "person", None)["stored"]
        # The voter and two votes made the third commit; the votes were answered while the
        # checkpoint they started was still held back: no vote waits for one.
        let_go.set()
        assert done.wait(30)
        assert ran == ["vote-checkpoint"]
        # The writer itself never checkpoints: SQLite's automatic one is off on it.
        writer = store._writer(True)
        assert writer.execute("PRAGMA wal_autocheckpoint").fetchone()[0] == 0
        # And the checkpoint did its work: the whole log is in the database.
        con = sqlite3.connect(url.removeprefix("sqlite:///"))
        busy, log, copied = con.execute("PRAGMA wal_checkpoint(PASSIVE)").fetchone()
        con.close()
        assert busy == 0 and log == copied
    finally:
        db.dispose()


def test_the_apps_shutdown_closes_the_vote_stores_connections(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'drivelab.db'}"
    slug = bench.make_study(url, ITEMS, 64)
    with TestClient(_app(url)) as c:
        c.post(f"/vote/{slug}/api/start", json={})
        item = c.get(f"/vote/{slug}/api/next").json()["item"]
        assert c.post(f"/vote/{slug}/api/votes", json={"item": item, "answer": "person"}).json()[
            "stored"
        ]
        votes: VoteStore = c.app.state.vote_store  # type: ignore[attr-defined]
        opened = [*votes._write_conns.values(), *votes._reads._conns]
        assert opened  # the vote wrote, the next item read, each on its own connection
    for conn in opened:
        with pytest.raises(sqlite3.ProgrammingError, match="closed"):
            conn.execute("SELECT 1")
    assert not votes._write_conns and not votes._reads._conns
