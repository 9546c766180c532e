from __future__ import annotations

import threading
import time
from collections.abc import Iterator

import httpx
import pytest
from httpx_sse import EventSource, ServerSentEvent

from backend.app import create_app
from backend.server import ThreadedServer
from backend.settings import Settings
from db import open_database, queue
from tests.backend.conftest import TOKEN

AUTH = {"Authorization": f"Bearer {TOKEN}"}


@pytest.fixture
def server(settings: Settings) -> Iterator[ThreadedServer]:
    settings.sse_poll_s = 0.05
    with ThreadedServer(create_app(settings)) as srv:
        yield srv


def _collect(
    url: str, headers: dict[str, str], n: int, out: list[ServerSentEvent], ready: threading.Event
) -> None:
    with httpx.stream("GET", url, headers=headers, timeout=30) as r:
        for ev in EventSource(r).iter_sse():
            if ev.event == "hello":
                ready.set()
                continue
            out.append(ev)
            if len(out) >= n:
                return


def test_job_progress_arrives_live_and_resumes(server: ThreadedServer, settings: Settings) -> None:
    db = open_database(settings.db_url, migrate=False)
    with db.write() as s:
        job_id = queue.enqueue(s, "demos", {}).id
    got: list[ServerSentEvent] = []
    ready = threading.Event()
    url = f"{server.url}/api/events?job_id={job_id}"
    t = threading.Thread(target=_collect, args=(url, AUTH, 2, got, ready))
    t.start()
    assert ready.wait(10)
    assert queue.claim(db, "w") is not None
    queue.heartbeat(db, job_id, "w", progress=0.25, message="a quarter", emit=True)
    t.join(10)
    assert [e.json()["status"] for e in got] == ["running", "running"]
    assert got[1].json()["progress"] == 0.25
    # Reconnect from the first event: exactly the later ones come again, then new ones.
    queue.finish(db, job_id, "w", "succeeded")
    again: list[ServerSentEvent] = []
    ready2 = threading.Event()
    headers = {**AUTH, "Last-Event-ID": str(got[0].id)}
    _collect(url, headers, 2, again, ready2)
    assert again[0].id == got[1].id
    assert again[1].json()["status"] == "succeeded"
    db.dispose()


def test_token_in_query_for_event_source(server: ThreadedServer) -> None:
    with httpx.stream("GET", f"{server.url}/api/events?duration_s=0.3&token={TOKEN}") as r:
        assert r.status_code == 200
        assert r.headers["content-type"].startswith("text/event-stream")
        events = list(EventSource(r).iter_sse())
    assert events[0].event == "hello"
    assert httpx.get(f"{server.url}/api/events?token=nope").status_code == 401


def test_server_stop_ends_open_streams(settings: Settings) -> None:
    srv = ThreadedServer(create_app(settings))
    srv.__enter__()
    done = threading.Event()

    def listen() -> None:
        try:
            with httpx.stream("GET", f"{srv.url}/api/events", headers=AUTH, timeout=30) as r:
                for _ in EventSource(r).iter_sse():
                    pass
        except httpx.HTTPError:
            pass
        done.set()

    threading.Thread(target=listen, daemon=True).start()
    time.sleep(0.5)
    srv.__exit__()
    assert not srv.thread.is_alive()
    assert done.wait(10)
