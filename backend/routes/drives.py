from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Query, Request
from fastapi.responses import Response
from sqlalchemy import Select, func, select

from backend.deps import SessionDep, TxDep
from backend.errors import field_error, not_found
from backend.schemas import MAX_ID, DriveOut, DriverOut, DriveSamples, ImportResult, Page, PathId
from db.models import Drive, Driver, Layout, Track
from db.store import load_drive, save_drive, unpack_samples

router = APIRouter(tags=["drives"])

Limit = Annotated[int, Query(ge=1, le=1000)]
Offset = Annotated[int, Query(ge=0, le=MAX_ID)]
Source = Literal["person", "synthetic", "agent", "import"]


def _drive_query() -> Select:
    return (
        select(Drive, Driver.name, Track.name, Layout.name, Layout.seed)
        .join(Driver, Driver.id == Drive.driver_id)
        .join(Layout, Layout.id == Drive.layout_id)
        .join(Track, Track.id == Layout.track_id)
    )


def _out(row: tuple) -> DriveOut:
    d, driver, track, layout, seed = row
    return DriveOut(
        id=d.id,
        driver_id=d.driver_id,
        driver=driver,
        track=track,
        layout=layout,
        layout_seed=seed,
        source=d.source,
        round=d.round,
        practice=d.practice,
        n_samples=d.n_samples,
        duration_s=d.duration_s,
        distance_m=d.distance_m,
        run_id=d.run_id,
        evaluation_id=d.evaluation_id,
        created_at=d.created_at,
    )


def _get(session: SessionDep, drive_id: int) -> Drive:
    drive = session.get(Drive, drive_id) if 1 <= drive_id <= MAX_ID else None
    if drive is None:
        raise not_found("drive", drive_id)
    return drive


@router.get("/drivers", response_model=Page[DriverOut])
def list_drivers(
    session: SessionDep,
    kind: Source | None = None,
    expert: bool | None = None,
    limit: Limit = 100,
    offset: Offset = 0,
) -> Page[DriverOut]:
    q = select(Driver)
    if kind is not None:
        q = q.where(Driver.kind == kind)
    if expert is not None:
        q = q.where(Driver.expert.is_(expert))
    total = session.scalar(select(func.count()).select_from(q.subquery())) or 0
    rows = session.scalars(q.order_by(Driver.id).limit(limit).offset(offset)).all()
    return Page(
        items=[DriverOut.model_validate(r) for r in rows], total=total, limit=limit, offset=offset
    )


@router.get("/drivers/{driver_id}", response_model=DriverOut)
def get_driver(session: SessionDep, driver_id: PathId) -> DriverOut:
    driver = session.get(Driver, driver_id) if 1 <= driver_id <= MAX_ID else None
    if driver is None:
        raise not_found("driver", driver_id)
    return DriverOut.model_validate(driver)


@router.get("/drives", response_model=Page[DriveOut])
def list_drives(
    session: SessionDep,
    driver: Annotated[str | None, Query(max_length=128)] = None,
    driver_id: Annotated[int | None, Query(ge=1, le=MAX_ID)] = None,
    source: Source | None = None,
    round: Annotated[int | None, Query(ge=0, le=10_000)] = None,
    track: Annotated[str | None, Query(max_length=64)] = None,
    layout: Annotated[str | None, Query(max_length=64)] = None,
    practice: bool | None = None,
    run_id: Annotated[int | None, Query(ge=1, le=MAX_ID)] = None,
    limit: Limit = 100,
    offset: Offset = 0,
) -> Page[DriveOut]:
    q = _drive_query()
    if driver is not None:
        q = q.where(Driver.name == driver)
    if driver_id is not None:
        q = q.where(Drive.driver_id == driver_id)
    if source is not None:
        q = q.where(Drive.source == source)
    if round is not None:
        q = q.where(Drive.round == round)
    if track is not None:
        q = q.where(Track.name == track)
    if layout is not None:
        q = q.where(Layout.name == layout)
    if practice is not None:
        q = q.where(Drive.practice.is_(practice))
    if run_id is not None:
        q = q.where(Drive.run_id == run_id)
    total = session.scalar(select(func.count()).select_from(q.subquery())) or 0
    rows = session.execute(q.order_by(Drive.id).limit(limit).offset(offset)).all()
    return Page(items=[_out(tuple(r)) for r in rows], total=total, limit=limit, offset=offset)


@router.get("/drives/{drive_id}", response_model=DriveOut)
def get_drive(session: SessionDep, drive_id: PathId) -> DriveOut:
    _get(session, drive_id)
    row = session.execute(_drive_query().where(Drive.id == drive_id)).one()
    return _out(tuple(row))


@router.get("/drives/{drive_id}/samples", response_model=DriveSamples)
def drive_samples(
    session: SessionDep,
    drive_id: PathId,
    every: Annotated[int, Query(ge=1, le=1000, description="keep every k-th sample")] = 1,
) -> DriveSamples:
    drive = _get(session, drive_id)
    cols = unpack_samples(drive.samples)
    return DriveSamples(id=drive.id, columns={k: v[::every].tolist() for k, v in cols.items()})


@router.get(
    "/drives/{drive_id}/csv",
    response_class=Response,
    responses={200: {"content": {"text/csv": {}}}},
)
def drive_csv(session: SessionDep, drive_id: PathId) -> Response:
    from workers.human.csvio import write_drives

    record = load_drive(session, _get(session, drive_id))
    return Response(
        write_drives([record]),
        media_type="text/csv",
        headers={"Content-Disposition": f'attachment; filename="drive-{drive_id}.csv"'},
    )


@router.post(
    "/drives/csv",
    status_code=201,
    response_model=ImportResult,
    openapi_extra={
        "requestBody": {
            "required": True,
            "content": {"text/csv": {"schema": {"type": "string"}}},
        }
    },
)
async def upload_csv(request: Request) -> ImportResult:
    """Import drives from a CSV body (size-limited); all rows or none are stored."""
    from fastapi.concurrency import run_in_threadpool

    body = await request.body()
    return await run_in_threadpool(_import_csv, request, body)


def _import_csv(request: Request, body: bytes) -> ImportResult:
    from workers.human.csvio import parse_drives
    from workers.sim import TRACKS

    try:
        text = body.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise field_error(["body"], f"CSV must be UTF-8 text: {exc}") from None
    if not text.strip():
        raise field_error(["body"], "empty CSV")
    try:
        records = parse_drives(text, "upload")
    except (ValueError, KeyError) as exc:
        raise field_error(["body"], f"invalid drive CSV: {exc}") from None
    if not records:
        raise field_error(["body"], "the CSV holds no drive")
    for r in records:
        if r.track not in TRACKS:
            raise field_error(["body", "track"], f"unknown track {r.track!r}", r.track)
    db = request.app.state.db
    with db.write() as s:
        ids = [save_drive(s, r).id for r in records]
    with db.read() as s:
        rows = s.execute(_drive_query().where(Drive.id.in_(ids)).order_by(Drive.id)).all()
        return ImportResult(drives=[_out(tuple(r)) for r in rows])


@router.delete("/drives/{drive_id}", status_code=204)
def delete_drive(session: TxDep, drive_id: PathId) -> None:
    drive = session.get(Drive, drive_id) if 1 <= drive_id <= MAX_ID else None
    if drive is None:
        raise not_found("drive", drive_id)
    session.delete(drive)
