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
from backend.errors import field_error, responses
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


async def start_cursor(
    request: Request,
    since: Annotated[
        int | None, Query(ge=0, le=MAX_ID, description="replay events after this id")
    ] = None,
    last_event_id: Annotated[
        str | None,
        Header(max_length=32, description="an event id (browsers send it on reconnect)"),
    ] = None,
) -> int:
    """The id after which the stream starts. A dependency, so that a bad one is a 422
    before the response starts, not a stream broken halfway through its first chunk."""
    value = (last_event_id or "").strip()
    if value:
        if not value.isdigit() or int(value) > MAX_ID:
            raise field_error(
                ["header", "last-event-id"], "must be an event id (a whole number)", value
            )
        return int(value)
    if since is not None:
        return since
    # No id (or an empty one): only events from now on.
    return await anyio.to_thread.run_sync(_newest, request.app.state.db)


@router.get(
    "/events",
    response_class=EventSourceResponse,
    dependencies=[Depends(require_admin_or_query)],
    responses=responses(401, 403),
)
async def events(
    request: Request,
    cursor: Annotated[int, Depends(start_cursor)],
    job_id: Annotated[int | None, Query(ge=1, le=MAX_ID)] = None,
    run_id: Annotated[int | None, Query(ge=1, le=MAX_ID)] = None,
    topic: Annotated[list[Topic] | None, Query()] = None,
    duration_s: Annotated[
        float | None, Query(gt=0, le=86_400, description="close the stream after this long")
    ] = None,
) -> AsyncIterator[ServerSentEvent]:
    """Stream of `job`, `metrics` and `run` events; without an id, only new ones.

    A `run` event carries the run's id and what changed (`changed`: the field names, and
    each field's new value).
    """
    db: Database = request.app.state.db
    # A threading.Event: the server sets it from its signal handler, before it waits for
    # open streams to end, so Ctrl-C does not hang on subscribers.
    stopping: threading.Event = request.app.state.stopping
    poll_s: float = request.app.state.settings.sse_poll_s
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
