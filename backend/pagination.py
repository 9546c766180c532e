"""One way to page a list: `limit`/`offset` query parameters and `Page` answers."""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated, Any, TypeVar

from fastapi import Query
from sqlalchemy import Select, func, select
from sqlalchemy.orm import Session

from backend.schemas import MAX_ID, Page

T = TypeVar("T")

Limit = Annotated[int, Query(ge=1, le=1000, description="items at most")]
Offset = Annotated[int, Query(ge=0, le=MAX_ID, description="items skipped")]


def total(session: Session, query: Select[Any]) -> int:
    return int(
        session.scalar(select(func.count()).select_from(query.order_by(None).subquery())) or 0
    )


def page(
    session: Session,
    query: Select[Any],
    out: Callable[[Any], T],
    limit: int,
    offset: int,
    *,
    scalars: bool = True,
) -> Page[T]:
    """One page of `query` (already ordered), each row made an item by `out`.

    `scalars`: rows are single entities (`select(Model)`); else tuples of columns.
    """
    window = query.limit(limit).offset(offset)
    rows = session.scalars(window).all() if scalars else session.execute(window).all()
    return Page(
        items=[out(r) for r in rows], total=total(session, query), limit=limit, offset=offset
    )
