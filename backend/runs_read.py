"""The run list: the dashboard's other hot read, served from the response cache.

Any change to any run bumps one revision (`db.revisions.RUNS`); while it holds, a page
asked for again (same filter, sort and window) is the body encoded the first time. A page
sorted by a metric depends on metric points too, which that revision does not count: it is
read afresh every time and carries no ETag.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from typing import Any

from sqlalchemy import ColumnElement, Float, and_, cast, func, literal, select, text
from sqlalchemy.orm import Session

from backend.exceptions import Invalid
from backend.response_cache import Body, VersionedCache
from backend.schemas import Page, RunOut
from db import revisions
from db.engine import Database
from db.models import MetricPoint, Run

COLUMN_SORTS = ("created_at", "updated_at", "name", "last_step", "id", "status")
METRIC_SORT = "metric:"
# `sort`: a column, or `metric:<name>` (its final value, the one at the newest step);
# a leading `-` sorts descending.
SORT_PATTERN = rf"^-?({'|'.join(COLUMN_SORTS)}|{METRIC_SORT}[A-Za-z0-9_./:-]{{1,64}})$"
CONFIG_KEY = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,63}(\.[A-Za-z_][A-Za-z0-9_]{0,63}){0,5}$")
ARCHIVED = ("exclude", "only", "include")


@dataclass(frozen=True)
class RunQuery:
    experiment_id: int | None = None
    status: str | None = None
    name: str | None = None
    sort: str = "-created_at"
    limit: int = 50
    offset: int = 0
    tags: tuple[str, ...] = ()  # every one of them
    config: tuple[tuple[str, Any], ...] = ()  # (dotted key, JSON value): all must match
    archived: str = "exclude"

    @property
    def by_metric(self) -> bool:
        return self.sort.lstrip("-").startswith(METRIC_SORT)


def parse_config_filters(raw: list[str] | None) -> tuple[tuple[str, Any], ...]:
    """`key=value` pairs (`total_steps=500`, `overrides.learning_rate=0.0001`,
    `policy=mdn`): the value is read as JSON, else taken as a string."""
    out = []
    for item in raw or []:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not CONFIG_KEY.match(key):
            raise Invalid(
                "a config filter is key=value, the key dotted names (overrides.learning_rate)",
                ["query", "config"],
                item,
            )
        try:
            parsed = json.loads(value)
        except ValueError:
            parsed = value
        if isinstance(parsed, dict | list):
            raise Invalid("a config filter compares one value", ["query", "config"], item)
        out.append((key, parsed))
    return tuple(out)


def _has_tag(dialect: str, tag: str, n: int) -> ColumnElement[bool]:
    if dialect == "postgresql":
        return text(f"CAST(runs.tags AS jsonb) @> CAST(:t{n} AS jsonb)").bindparams(
            **{f"t{n}": json.dumps([tag])}
        )
    return text(
        f"EXISTS (SELECT 1 FROM json_each(runs.tags) WHERE json_each.value = :t{n})"
    ).bindparams(**{f"t{n}": tag})


def _config_is(dialect: str, key: str, value: Any, n: int) -> ColumnElement[bool]:
    if dialect == "postgresql":
        path = "{" + ",".join(key.split(".")) + "}"
        expected = value if isinstance(value, str) else json.dumps(value)
        if isinstance(value, bool):
            expected = "true" if value else "false"
        return text(f"(runs.config #>> CAST(:p{n} AS text[])) = :v{n}").bindparams(
            **{f"p{n}": path, f"v{n}": expected}
        )
    extracted = func.json_extract(Run.config, literal("$." + key))
    if value is None:
        return extracted.is_(None)
    if isinstance(value, bool):
        return extracted == (1 if value else 0)
    if isinstance(value, int | float):
        return cast(extracted, Float) == float(value)
    return extracted == value


def _final_metric(name: str) -> Any:
    return (
        select(MetricPoint.value)
        .where(MetricPoint.run_id == Run.id, MetricPoint.name == name)
        .order_by(MetricPoint.step.desc())
        .limit(1)
        .scalar_subquery()
    )


def encode(session: Session, rq: RunQuery) -> bytes:
    dialect = session.get_bind().dialect.name
    cond: list[Any] = []
    if rq.experiment_id is not None:
        cond.append(Run.experiment_id == rq.experiment_id)
    if rq.status is not None:
        cond.append(Run.status == rq.status)
    if rq.name:
        cond.append(Run.name.contains(rq.name, autoescape=True))
    if rq.archived == "exclude":
        cond.append(Run.archived_at.is_(None))
    elif rq.archived == "only":
        cond.append(Run.archived_at.is_not(None))
    cond += [_has_tag(dialect, t, i) for i, t in enumerate(rq.tags)]
    cond += [_config_is(dialect, k, v, i) for i, (k, v) in enumerate(rq.config)]
    q = select(Run).where(and_(True, *cond))
    field = rq.sort.lstrip("-")
    desc = rq.sort.startswith("-")
    if field.startswith(METRIC_SORT):
        key = _final_metric(field[len(METRIC_SORT) :])
        # Runs without the metric go last either way.
        order = [key.is_(None), key.desc() if desc else key.asc()]
    else:
        col = getattr(Run, field)
        order = [col.desc() if desc else col.asc()]
    total = session.scalar(select(func.count()).select_from(q.subquery())) or 0
    # Plain rows: ORM objects cost more than the query on this path.
    rows = session.execute(
        q.with_only_columns(*Run.__table__.columns)
        .order_by(*order, Run.id.desc())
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
    version = None if rq.by_metric else revisions.current(db, revisions.RUNS)

    async def build(_old: Body | None) -> Body:
        with db.read() as s:
            return Body(
                None if rq.by_metric else revisions.in_session(s, revisions.RUNS), encode(s, rq)
            )

    entry = await cache.get(("runs", rq), version, build)
    return entry.body, cache.etag("r", entry, rq)
