"""Admin side of the blind Turing test: make, open, pause and close studies; read results.

Every route here needs the admin (token or browser session); the public voting side is
`backend/routes/vote.py`, with its own paths, cookie and answer shapes.
"""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Path, Query, Request
from fastapi.responses import Response
from pydantic import BaseModel, ConfigDict, Field
from sqlalchemy import func, select

from backend.deps import SessionDep, TxDep
from backend.errors import responses
from backend.exceptions import Invalid
from backend.schemas import MAX_ID
from backend.studies import crud
from backend.studies.clips import BuildError, build_clips
from db.models import Drive, Driver, Evaluation, Layout, Track
from db.studies import Study

router = APIRouter(tags=["studies"])

StudyId = Annotated[int, Path(ge=1, le=2**62)]


class StudyIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str = Field(min_length=1, max_length=128)
    mode: Literal["single", "pair"] = "single"
    human_drive_ids: list[Annotated[int, Field(ge=1, le=MAX_ID)]] = Field(
        min_length=1, max_length=1000
    )
    evaluation_ids: list[Annotated[int, Field(ge=1, le=MAX_ID)]] = Field(
        min_length=1, max_length=20
    )
    clip_length_s: float = Field(20.0, ge=5.0, le=60.0, description="seconds per clip")
    n_clips: int = Field(20, ge=2, le=400, description="clips (single mode) or pairs (pair mode)")
    stretches_m: list[Annotated[float, Field(ge=0)]] | None = Field(
        None,
        max_length=50,
        description="start stations of the stretches (each holds a barricade); none: all",
    )
    intro: str = Field("", max_length=4000)
    consent: str = Field("", max_length=4000)
    show_labels: bool = Field(False, description="tell a voter the truth after each vote")
    open_when_built: bool = False


class StudyOut(BaseModel):
    id: int
    name: str
    mode: str
    status: str
    build_status: str
    build_message: str
    vote_url: str
    clip_length_s: float
    n_clips: int
    intro: str
    consent: str
    show_labels: bool
    items: int
    votes: int
    voters: int
    # Which kinds of human drives it holds: "synthetic" ones are labelled so everywhere.
    human_truths: list[str]
    place: dict[str, Any] | None
    created_at: datetime
    opened_at: datetime | None
    closed_at: datetime | None


class StudyPage(BaseModel):
    items: list[StudyOut]
    total: int
    limit: int
    offset: int


def _out(request: Request, study: Study, n: dict[str, int]) -> StudyOut:
    humans = study.config.get("human_truths") or []
    return StudyOut(
        id=study.id,
        name=study.name,
        mode=study.mode,
        status=study.status,
        build_status=study.build_status,
        build_message=study.build_message,
        vote_url=str(request.base_url).rstrip("/") + crud.vote_path(study),
        clip_length_s=study.clip_length_s,
        n_clips=study.n_clips,
        intro=study.intro,
        consent=study.consent,
        show_labels=study.show_labels,
        items=n["items"],
        votes=n["votes"],
        voters=n["voters"],
        human_truths=humans,
        place=study.config.get("place"),
        created_at=study.created_at,
        opened_at=study.opened_at,
        closed_at=study.closed_at,
    )


@router.get("/studies", response_model=StudyPage)
def list_studies(
    request: Request,
    session: SessionDep,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
    offset: Annotated[int, Query(ge=0, le=2**62)] = 0,
) -> StudyPage:
    total = session.scalar(select(func.count()).select_from(Study)) or 0
    rows = session.scalars(select(Study).order_by(Study.id.desc()).limit(limit).offset(offset))
    studies = list(rows)
    n = crud.counts(session, [s.id for s in studies])
    return StudyPage(
        items=[_out(request, s, n[s.id]) for s in studies], total=total, limit=limit, offset=offset
    )


@router.post("/studies", status_code=201, response_model=StudyOut, responses=responses(422))
def create_study(request: Request, session: TxDep, body: StudyIn) -> StudyOut:
    """Make a study and build its clips now (a few seconds); nothing is kept if they fail."""
    if body.mode == "single" and body.n_clips % 2:
        raise Invalid("single mode needs an even number of clips", ["body", "n_clips"])
    study = crud.create_study(session, body.model_dump())
    try:
        build_clips(session, study)
    except BuildError as exc:
        raise Invalid(str(exc), ["body", exc.field]) from exc
    session.flush()
    return _out(request, study, crud.counts(session, [study.id])[study.id])


@router.get("/studies/sources")
def study_sources(session: SessionDep) -> dict[str, Any]:
    """What a study can be made of: human drives by driver and agent evaluations, by place."""
    drives = session.execute(
        select(Drive.id, Drive.source, Driver.name, Track.name, Layout.name, Layout.seed)
        .join(Driver, Driver.id == Drive.driver_id)
        .join(Layout, Layout.id == Drive.layout_id)
        .join(Track, Track.id == Layout.track_id)
        .where(Drive.source.in_(("person", "synthetic")), Drive.practice.is_(False))
        .order_by(Drive.id)
    ).all()
    humans: dict[tuple[str, str, str], dict[str, Any]] = {}
    for did, source, driver, track, layout, _seed in drives:
        g = humans.setdefault(
            (driver, track, layout),
            {"driver": driver, "source": source, "track": track, "layout": layout, "drive_ids": []},
        )
        g["drive_ids"].append(did)
    evs = session.execute(
        select(Evaluation, Track.name, Layout.name, func.count(Drive.id))
        .join(Layout, Layout.id == Evaluation.layout_id)
        .join(Track, Track.id == Layout.track_id)
        .join(Drive, Drive.evaluation_id == Evaluation.id)
        .group_by(Evaluation.id, Track.name, Layout.name)
        .order_by(Evaluation.id.desc())
    ).all()
    return {
        "humans": list(humans.values()),
        "evaluations": [
            {
                "id": ev.id,
                "run_id": ev.run_id,
                "mode": ev.mode,
                "track": track,
                "layout": layout,
                "drives": n,
                "created_at": ev.created_at,
            }
            for ev, track, layout, n in evs
        ],
    }


@router.get("/studies/{study_id}", response_model=StudyOut, responses=responses(404))
def get_study(request: Request, session: SessionDep, study_id: StudyId) -> StudyOut:
    study = crud.get_study(session, study_id)
    return _out(request, study, crud.counts(session, [study.id])[study.id])


@router.post("/studies/{study_id}/{action}", response_model=StudyOut, responses=responses(404, 409))
def change_status(
    request: Request,
    session: TxDep,
    study_id: StudyId,
    action: Literal["open", "pause", "close"],
) -> StudyOut:
    study = crud.change_status(session, crud.get_study(session, study_id), action)
    session.flush()
    votes = getattr(request.app.state, "vote_store", None)
    if votes is not None:
        # This process's voting side at once; other processes within STUDY_TTL_S.
        votes.forget(study.slug)
    return _out(request, study, crud.counts(session, [study.id])[study.id])


@router.get("/studies/{study_id}/results", responses=responses(404))
def study_results(session: SessionDep, study_id: StudyId) -> dict[str, Any]:
    """Accuracy with a Wilson 95 % interval and an exact binomial p against 50 %, live."""
    return crud.results(session, crud.get_study(session, study_id))


@router.get(
    "/studies/{study_id}/votes.csv",
    responses={200: {"content": {"text/csv": {}}}, **responses(404)},
)
def study_votes_csv(session: SessionDep, study_id: StudyId) -> Response:
    study = crud.get_study(session, study_id)
    return Response(
        crud.votes_csv(session, study),
        media_type="text/csv",
        headers={"Content-Disposition": f'attachment; filename="study-{study.id}-votes.csv"'},
    )
