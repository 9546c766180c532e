"""Many voters at once: every concurrent vote is stored, the writers of one API process queue
on its own lock rather than on SQLite's polling busy handler, and the voting benchmark plays
one browser per voter (its own cookie jar and connection, not one shared pool).

No wall-clock assertions: these check the structure whose absence made votes wait seconds
(README, "Turing test", "Load")."""

from __future__ import annotations

import asyncio
import gc
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import httpx
import pytest
from sqlalchemy import text

from backend.app import create_app
from backend.server import ThreadedServer
from backend.settings import Settings
from backend.studies import bench
from backend.studies.limits import Limiter, VoteLimits
from backend.studies.voting import VoteStore
from db import open_database

THREADS = 32
VOTES_PER_THREAD = 2


class _CountingWriter:
    """Wraps `VoteStore._transaction`: counts threads inside a write transaction, from
    BEGIN IMMEDIATE (where SQLite's lock is contended) to its commit."""

    def __init__(self, transaction: Any) -> None:
        self.transaction = transaction
        self.inside = 0
        self.most = 0
        self.calls = 0
        self.lock = threading.Lock()

    @contextmanager
    def __call__(self, wait: bool = True) -> Iterator[Any]:
        with self.lock:
            self.inside += 1
            self.calls += 1
            self.most = max(self.most, self.inside)
        try:
            with self.transaction(wait) as one:
                yield one
        finally:
            with self.lock:
                self.inside -= 1


def test_concurrent_votes_are_all_stored_one_sqlite_writer_per_process(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'drivelab.db'}"
    slug = bench.make_study(url, THREADS * VOTES_PER_THREAD, 64)
    db = open_database(url)
    try:
        store = VoteStore(db)
        study = store.study(slug)
        voters = [store.new_voter(study, "127.0.0.1")[0] for _ in range(THREADS)]
        public_of = {i.id: i.public_id for i in store.items(study).values()}
        counting = _CountingWriter(store._transaction)
        store._transaction = counting  # type: ignore[method-assign]
        start = threading.Barrier(THREADS)
        answers: list[bool] = []
        failures: list[BaseException] = []

        def voter(k: int) -> None:
            try:
                start.wait(timeout=30)
                for item_id in store.order(study, voters[k])[:VOTES_PER_THREAD]:
                    vote = store.vote(study, voters[k], public_of[item_id], "person", None)
                    answers.append(vote["stored"])
            except BaseException as exc:  # reported by the main thread, not swallowed
                failures.append(exc)

        threads = [threading.Thread(target=voter, args=(k,)) for k in range(THREADS)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=60)
        assert not failures, failures[:3]
        assert answers == [True] * (THREADS * VOTES_PER_THREAD)
        with db.engine.connect() as c:
            stored = c.execute(text("SELECT count(*) FROM study_votes")).scalar()
        assert stored == THREADS * VOTES_PER_THREAD
        # 32 threads released at once, and never two of them at SQLite's write lock.
        assert counting.calls == THREADS * VOTES_PER_THREAD and counting.most == 1
    finally:
        db.dispose()


def test_the_benchmark_plays_one_browser_per_voter(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    url = f"sqlite:///{tmp_path / 'drivelab.db'}"
    app = create_app(Settings(db_url=url, admin_token="bench-token-0123456789abcdef"))
    app.state.vote_limits = VoteLimits(Limiter(0), Limiter(0), Limiter(0))
    slug = bench.make_study(url, 6, 64)
    made: list[httpx.Limits] = []

    class Browser(httpx.AsyncClient):
        def __init__(self, **kw: Any) -> None:
            made.append(kw["limits"])
            super().__init__(**kw)

    monkeypatch.setattr(httpx, "AsyncClient", Browser)
    # The collection before the run takes longer than the whole run (a large heap beside a
    # test suite did): the run's time starts after it, so the voters still vote.
    collect = gc.collect
    monkeypatch.setattr(gc, "collect", lambda *a: (time.sleep(3.5), collect(*a))[1])
    with ThreadedServer(app) as server:
        # A first voter outside the run: the server's first requests load what it serves.
        with httpx.Client(base_url=f"{server.url}/vote/{slug}", timeout=60) as first:
            assert first.post("/api/start", json={}).status_code == 200
            assert first.get("/api/next").status_code == 200
        run = asyncio.run(bench.run_voters(f"{server.url}/vote/{slug}", 4, 3.0, 0.0))
    monkeypatch.setattr(gc, "collect", collect)
    assert run["wall_s"] >= 3.0
    # Every voter session ran on a client of its own with a single connection; each one's
    # cookie made it a voter (a 403 would be counted in refused).
    assert run["acks"] > 0 and run["errors"] == 0 and run["refused"] == {}, str(run)
    assert len(made) == run["voter_sessions"] >= 4
    assert all(lim.max_connections == bench.VOTER_CONNECTIONS == 1 for lim in made)
    db = open_database(url)
    try:
        with db.engine.connect() as c:
            voters = c.execute(text("SELECT count(*) FROM study_voters")).scalar()
            votes = c.execute(text("SELECT count(*) FROM study_votes")).scalar()
    finally:
        db.dispose()
    assert voters == run["voter_sessions"] + 1 and votes == run["acks"]


def test_the_benchmarks_voters_watch_a_clip_unless_told_not_to(capsys) -> None:
    assert bench.DEFAULT_THINK_S > 0  # the default is a person, `--think-s 0` the capacity
    for bad in ("-1", "61"):
        with pytest.raises(SystemExit) as stop:
            bench.main(["--think-s", bad, "--seconds", "60"])
        assert stop.value.code == 2
        assert "--think-s" in capsys.readouterr().err
