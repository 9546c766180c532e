"""The run list: the dashboard's other hot read, served from the response cache.

Any change to any run bumps one revision (`db.revisions.RUNS`); while it holds, a page
asked for again (same filter, sort and window) is the body encoded the first time.
"""

from __future__ import annotations

from dataclasses import dataclass

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.response_cache import Body, VersionedCache
from backend.schemas import Page, RunOut
from db import revisions
from db.engine import Database
from db.models import Run


@dataclass(frozen=True)
class RunQuery:
    experiment_id: int | None = None
    status: str | None = None
    name: str | None = None
    sort: str = "-created_at"
    limit: int = 50
    offset: int = 0


def encode(session: Session, rq: RunQuery) -> bytes:
    q = select(Run)
    if rq.experiment_id is not None:
        q = q.where(Run.experiment_id == rq.experiment_id)
    if rq.status is not None:
        q = q.where(Run.status == rq.status)
    if rq.name:
        q = q.where(Run.name.contains(rq.name, autoescape=True))
    col = getattr(Run, rq.sort.lstrip("-"))
    order = col.desc() if rq.sort.startswith("-") else col.asc()
    total = session.scalar(select(func.count()).select_from(q.subquery())) or 0
    # Plain rows: ORM objects cost more than the query on this path.
    rows = session.execute(
        q.with_only_columns(*Run.__table__.columns)
        .order_by(order, Run.id.desc())
        .limit(rq.limit)
        .offset(rq.offset)
    ).all()
    page = Page[RunOut](
        items=[RunOut.model_validate(r._mapping) for r in rows],
        total=total,
        limit=rq.limit,
        offset=rq.offset,
    )
    return page.model_dump_json().encode()


async def read(db: Database, cache: VersionedCache[Body], rq: RunQuery) -> tuple[bytes, str | None]:
    """(JSON body, ETag or None) of one page of runs.

    On the event loop, build included: a page is at most 1000 rows of an indexed read (a
    few ms), and a build happens once per change of any run, not once per request.
    """
    version = revisions.current(db, revisions.RUNS)

    async def build(_old: Body | None) -> Body:
        with db.read() as s:
            return Body(revisions.in_session(s, revisions.RUNS), encode(s, rq))

    entry = await cache.get(("runs", rq), version, build)
    return entry.body, cache.etag("r", entry, rq)
