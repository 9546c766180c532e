"""The 3D view's side of the API: where it listens, and what a page asks it to show.

A page's choice (a run, an evaluation, a drive, a GP fit) is written as a `scene` event in
the events table; the scene server follows that table and loads the choice in the
background, so the API does no 3D work.
"""

from __future__ import annotations

from typing import Literal

from fastapi import APIRouter, Request
from pydantic import BaseModel, Field
from sqlalchemy import select

from backend.deps import SessionDep, TxDep
from backend.errors import not_found, responses
from backend.schemas import MAX_ID
from db.models import Drive, Evaluation, Event, GPFit, Run

router = APIRouter(tags=["scene"])

SCENE_TOPIC = "scene"
Kind = Literal["drive", "run", "evaluation", "gp_fit"]
TABLES = {"drive": Drive, "run": Run, "evaluation": Evaluation, "gp_fit": GPFit}


class SceneSelection(BaseModel):
    kind: Kind
    id: int = Field(ge=1, le=MAX_ID)


class SceneInfo(BaseModel):
    port: int | None = Field(description="the viser server's port on this host; null: not running")
    selection: SceneSelection | None = Field(description="what the view shows now")


class SelectionOut(SceneSelection):
    event_id: int


def latest_selection(session) -> SceneSelection | None:
    data = session.scalar(
        select(Event.data).where(Event.topic == SCENE_TOPIC).order_by(Event.id.desc()).limit(1)
    )
    try:
        return SceneSelection.model_validate(data) if data else None
    except ValueError:
        return None


@router.get("/scene", response_model=SceneInfo)
def scene_info(request: Request, session: SessionDep) -> SceneInfo:
    return SceneInfo(
        port=request.app.state.settings.scene_port, selection=latest_selection(session)
    )


@router.post("/scene/selection", response_model=SelectionOut, responses=responses(404))
def select_for_scene(body: SceneSelection, session: TxDep) -> SelectionOut:
    """Show a run (its newest evaluation), an evaluation, a drive or a GP fit in the view."""
    if session.get(TABLES[body.kind], body.id) is None:
        raise not_found(body.kind.replace("_", " "), body.id, ["body", "id"])
    event = Event(topic=SCENE_TOPIC, data={"kind": body.kind, "id": body.id})
    session.add(event)
    session.flush()
    return SelectionOut(kind=body.kind, id=body.id, event_id=event.id)
