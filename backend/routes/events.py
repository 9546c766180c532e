"""Live updates by Server-Sent Events, read from the `events` table.

Workers write an event in the same transaction as the change it reports (job status and
progress, new metric points), so the stream never shows something the database does not
hold. The event id is the table's id: a client reconnecting with `Last-Event-ID` (browsers
do this by themselves) gets exactly the events it missed.
"""

from __future__ import annotations

import json
import threading
from collections.abc import AsyncIterator
from typing import Annotated, Literal

import anyio
from fastapi import APIRouter, Depends, Header, Query, Request
from fastapi.sse import EventSourceResponse, ServerSentEvent
from sqlalchemy import func, select

from backend.auth import require_admin_or_query
from backend.errors import field_error
from backend.schemas import MAX_ID
from db.engine import Database
from db.models import Event

router = APIRouter(tags=["events"])

BATCH = 500
Topic = Literal["job", "metrics", "run"]


def _fetch(
    db: Database, after: int, job_id: int | None, run_id: int | None, topics: list[str] | None
) -> list[tuple[int, str, str]]:
    q = select(Event.id, Event.topic, Event.data).where(Event.id > after)
    if job_id is not None:
        q = q.where(Event.job_id == job_id)
    if run_id is not None:
        q = q.where(Event.run_id == run_id)
    if topics:
        q = q.where(Event.topic.in_(topics))
    with db.read() as s:
        rows = s.execute(q.order_by(Event.id).limit(BATCH)).all()
    return [(r.id, r.topic, json.dumps(r.data, separators=(",", ":"))) for r in rows]


def _newest(db: Database) -> int:
    with db.read() as s:
        return int(s.scalar(select(func.max(Event.id))) or 0)


@router.get(
    "/events",
    response_class=EventSourceResponse,
    dependencies=[Depends(require_admin_or_query)],
)
async def events(
    request: Request,
    job_id: Annotated[int | None, Query(ge=1, le=MAX_ID)] = None,
    run_id: Annotated[int | None, Query(ge=1, le=MAX_ID)] = None,
    topic: Annotated[list[Topic] | None, Query()] = None,
    since: Annotated[
        int | None, Query(ge=0, le=MAX_ID, description="replay events after this id")
    ] = None,
    last_event_id: Annotated[str | None, Header(max_length=32)] = None,
    duration_s: Annotated[
        float | None, Query(gt=0, le=86_400, description="close the stream after this long")
    ] = None,
) -> AsyncIterator[ServerSentEvent]:
    """Stream of `job`, `metrics` and `run` events; without an id, only new ones."""
    db: Database = request.app.state.db
    # A threading.Event: the server sets it from its signal handler, before it waits for
    # open streams to end, so Ctrl-C does not hang on subscribers.
    stopping: threading.Event = request.app.state.stopping
    poll_s: float = request.app.state.settings.sse_poll_s
    if last_event_id is not None:
        try:
            cursor = int(last_event_id)
        except ValueError:
            raise field_error(["header", "last-event-id"], "must be an event id") from None
    elif since is not None:
        cursor = since
    else:
        cursor = await anyio.to_thread.run_sync(_newest, db)
    topics = list(topic) if topic else None
    deadline = None if duration_s is None else anyio.current_time() + duration_s

    # Tell the browser how soon to reconnect, and give the client its starting point.
    yield ServerSentEvent(event="hello", id=str(cursor), data={"cursor": cursor}, retry=1000)
    while not stopping.is_set():
        if deadline is not None and anyio.current_time() >= deadline:
            return
        rows = await anyio.to_thread.run_sync(_fetch, db, cursor, job_id, run_id, topics)
        for event_id, name, data in rows:
            cursor = event_id
            yield ServerSentEvent(id=str(event_id), event=name, raw_data=data)
        if len(rows) < BATCH:
            await anyio.sleep(poll_s)
