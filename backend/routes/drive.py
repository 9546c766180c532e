"""The drive page's API: its choices, the people who drove, and the WebSocket it drives over.

`router` goes under /api with the admin check; `ws_router` is `/ws/drive`, which checks the
Bearer token or the browser's session cookie itself (a handshake carries no CSRF header).
"""

from __future__ import annotations

import anyio
from fastapi import APIRouter, WebSocket
from pydantic import BaseModel, Field

from backend.auth import websocket_allowed
from backend.deps import DatabaseDep
from backend.drive import store
from backend.drive.connection import NAME_MAX_CHARS, DriveConnection
from backend.drive.session import MAX_ROUNDS, MIN_ROUND_LENGTH_M

router = APIRouter(tags=["drive"])
ws_router = APIRouter()


class DriveChoices(BaseModel):
    tracks: list[str]
    layouts: list[str]
    track: str = Field(description="the default track")
    layout: str = Field(description="the default layout")
    practice_rounds: int = 2
    rounds: int = 8
    max_rounds: int = MAX_ROUNDS
    min_round_length_m: float = MIN_ROUND_LENGTH_M
    name_max_chars: int = NAME_MAX_CHARS
    participants: list[str] = Field(description="people who drove before")


@router.get("/drive/choices", response_model=DriveChoices)
def drive_choices(db: DatabaseDep) -> DriveChoices:
    from workers.sim import LAYOUTS, TRACKS

    return DriveChoices(
        tracks=list(TRACKS),
        layouts=list(LAYOUTS),
        track="paper",
        layout="paper17",
        participants=store.person_names(db),
    )


@ws_router.websocket("/ws/drive")
async def drive_socket(websocket: WebSocket) -> None:
    if not await anyio.to_thread.run_sync(websocket_allowed, websocket):
        # Before accept: the handshake is refused with HTTP 403.
        await websocket.close(code=1008, reason="sign in first")
        return
    await websocket.accept()
    await DriveConnection(websocket, websocket.app.state.db).run()
