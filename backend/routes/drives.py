from __future__ import annotations

import csv
import hashlib
from typing import Annotated

from fastapi import APIRouter, Query, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse, Response
from sqlalchemy import select

from backend import crud
from backend.crud import fetch
from backend.deps import SessionDep, TxDep
from backend.errors import field_error, responses
from backend.pagination import Limit, Offset, page
from backend.schemas import DriveOut, DriverOut, DriveSamples, ImportResult, Page, PathId
from db.models import Drive, Driver, Layout, Track
from db.store import DriveFilter, drive_query, load_drive, save_drive, unpack_samples
from workers.human.drive import DriveSource

router = APIRouter(tags=["drives"])

# What an upload may be: a CSV body, or a form with the file in its `file` field.
CSV_TYPES = ("text/csv", "text/plain", "application/csv", "application/octet-stream")
FORM_TYPE = "multipart/form-data"
_NAMED = (Driver.name, Track.name, Layout.name, Layout.seed)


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
    return fetch(session, Drive, drive_id, "drive", ["path", "drive_id"])


@router.get("/drivers", response_model=Page[DriverOut])
def list_drivers(
    session: SessionDep,
    kind: DriveSource | None = None,
    expert: bool | None = None,
    limit: Limit = 100,
    offset: Offset = 0,
) -> Page[DriverOut]:
    q = select(Driver)
    if kind is not None:
        q = q.where(Driver.kind == kind)
    if expert is not None:
        q = q.where(Driver.expert.is_(expert))
    return page(session, q.order_by(Driver.id), DriverOut.model_validate, limit, offset)


@router.get("/drivers/{driver_id}", response_model=DriverOut)
def get_driver(session: SessionDep, driver_id: PathId) -> DriverOut:
    driver = fetch(session, Driver, driver_id, "driver", ["path", "driver_id"])
    return DriverOut.model_validate(driver)


@router.get("/drives", response_model=Page[DriveOut])
def list_drives(
    session: SessionDep,
    driver: Annotated[str | None, Query(max_length=128)] = None,
    driver_id: Annotated[int | None, Query(ge=1, le=2**62)] = None,
    source: DriveSource | None = None,
    round: Annotated[int | None, Query(ge=0, le=10_000)] = None,
    track: Annotated[str | None, Query(max_length=64)] = None,
    layout: Annotated[str | None, Query(max_length=64)] = None,
    practice: bool | None = None,
    run_id: Annotated[int | None, Query(ge=1, le=2**62)] = None,
    limit: Limit = 100,
    offset: Offset = 0,
) -> Page[DriveOut]:
    f = DriveFilter(track, layout, driver, driver_id, source, round, practice, run_id)
    q = drive_query(f, *_NAMED).order_by(Drive.id)
    return page(session, q, lambda r: _out(tuple(r)), limit, offset, scalars=False)


@router.get("/drives/{drive_id}", response_model=DriveOut)
def get_drive(session: SessionDep, drive_id: PathId) -> DriveOut:
    _get(session, drive_id)
    row = session.execute(drive_query(DriveFilter(), *_NAMED).where(Drive.id == drive_id)).one()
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
    responses={
        200: {"model": ImportResult, "description": "this very file was stored before"},
        **responses(413, 415, 422),
    },
    openapi_extra={
        "requestBody": {
            "required": True,
            "content": {
                "text/csv": {"schema": {"type": "string"}},
                FORM_TYPE: {
                    "schema": {
                        "type": "object",
                        "properties": {"file": {"type": "string", "format": "binary"}},
                        "required": ["file"],
                    }
                },
            },
        }
    },
)
async def upload_csv(request: Request) -> Response:
    """Import drives from a CSV (`curl -F file=@drive.csv`, or the CSV as the body, type
    text/csv); all rows or none are stored. A file uploaded before is not stored again:
    the answer is then 200 with the drives stored the first time."""
    kind = request.headers.get("content-type", "").split(";")[0].strip().lower()
    loc: list[str | int] = ["body"]
    if kind == FORM_TYPE:
        loc = ["body", "file"]
        form = await request.form(max_files=1, max_fields=10)
        upload = form.get("file")
        if upload is None or isinstance(upload, str):
            raise field_error(loc, "send the CSV as the form's file field (-F file=@drive.csv)")
        body = await upload.read()
    elif kind in CSV_TYPES:
        body = await request.body()
    else:
        raise _unsupported(kind)
    result, created = await run_in_threadpool(_import_csv, request, body, loc)
    return JSONResponse(result.model_dump(mode="json"), status_code=201 if created else 200)


def _unsupported(kind: str) -> Exception:
    from starlette.exceptions import HTTPException

    return HTTPException(
        415,
        detail=[
            {
                "type": "unsupported_media_type",
                "loc": ["header", "content-type"],
                "msg": f"send text/csv or {FORM_TYPE}, not {kind or 'no Content-Type'}",
            }
        ],
    )


def _import_csv(request: Request, body: bytes, loc: list[str | int]) -> tuple[ImportResult, bool]:
    from workers.human.csvio import parse_drives
    from workers.sim import TRACKS

    digest = hashlib.sha256(body).hexdigest()
    try:
        text = body.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise field_error(
            loc, f"CSV must be UTF-8 text: {exc.reason} at byte {exc.start}"
        ) from None
    if not text.strip():
        raise field_error(loc, "empty CSV")
    # Old Mac files end lines with CR alone, which the csv module takes for a field's text.
    text = text.replace("\r\n", "\n").replace("\r", "\n")
    try:
        records = parse_drives(text, "upload")
    except csv.Error as exc:
        raise field_error(loc, f"invalid CSV: {exc}") from None
    except (ValueError, KeyError) as exc:
        raise field_error(loc, f"invalid drive CSV: {exc}") from None
    if not records:
        raise field_error(loc, "the CSV holds no drive")
    for r in records:
        if r.track not in TRACKS:
            raise field_error([*loc, "track"], f"unknown track {r.track!r}", r.track)
    db = request.app.state.db
    with db.write() as s:
        # Inside the write transaction: two uploads of one file at once store it once.
        ids = list(s.scalars(select(Drive.id).where(Drive.content_sha256 == digest)))
        created = not ids
        if created:
            ids = [save_drive(s, r, content_sha256=digest).id for r in records]
    with db.read() as s:
        q = drive_query(DriveFilter(), *_NAMED).where(Drive.id.in_(ids)).order_by(Drive.id)
        drives = [_out(tuple(r)) for r in s.execute(q).all()]
    return ImportResult(drives=drives, sha256=digest, duplicate=not created), created


@router.delete("/drives/{drive_id}", status_code=204, responses=responses(409))
def delete_drive(session: TxDep, drive_id: PathId) -> None:
    """Delete a drive; 409 while a GP fit is made from it (delete the fit first)."""
    crud.delete_drive(session, drive_id)
