"""A driving session over one WebSocket: the simulator stepped at 10 Hz on the server.

Messages are JSON objects with a `type`:

browser -> server
  start    {participant, track, layout, layout_seed, practice_rounds, rounds,
            round_length_m, session_key?}  (a known session_key resumes that session)
  go       {}                        start the next round
  controls {steering, torque, seq}   the newest controls; each tick applies the latest
server -> browser
  ready     {session_key, next_round, total_rounds, plan, round_length_m}
  state     {t, x, y, heading_rad, speed_kmh, s, D, lap, steering, torque, round, practice,
             progress, near, ack, late_ms}  once per 10 Hz tick (ack: the controls' seq)
  round_end {round, practice, completed, reason, drive_id, next_round, finished}
  error     {detail: [{type, loc, msg}]}  the API's error shape

The ticks keep absolute deadlines (start + k * 100 ms), so one slow tick does not shift
the ones after it; `late_ms` says how far past its deadline a tick ran.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import time
import uuid
from typing import Annotated, Any

import anyio
from pydantic import BaseModel, Field, ValidationError, field_validator
from starlette.websockets import WebSocket, WebSocketDisconnect

from backend.drive import store
from backend.drive.session import MAX_ROUNDS, MIN_ROUND_LENGTH_M, DriveSession, SessionPlan
from db.engine import Database
from workers.human.drive import SAMPLE_RATE_HZ

TICK_S = 1.0 / SAMPLE_RATE_HZ
NAME_MAX_CHARS = 64


class StartMessage(BaseModel):
    participant: Annotated[str, Field(min_length=1, max_length=NAME_MAX_CHARS)]
    track: str = "paper"
    layout: str = "paper17"
    layout_seed: Annotated[int | None, Field(ge=0, le=2**31 - 1)] = None
    practice_rounds: Annotated[int, Field(ge=0, le=MAX_ROUNDS)] = 2
    rounds: Annotated[int, Field(ge=1, le=MAX_ROUNDS)] = 8
    round_length_m: Annotated[float | None, Field(ge=MIN_ROUND_LENGTH_M, le=100_000)] = None
    session_key: Annotated[str | None, Field(min_length=8, max_length=64)] = None

    @field_validator("participant")
    @classmethod
    def _name(cls, v: str) -> str:
        v = " ".join(v.split())
        if not v or not v.isprintable():
            raise ValueError("type a name: letters, digits, spaces")
        return v

    @field_validator("track")
    @classmethod
    def _track(cls, v: str) -> str:
        from workers.sim import TRACKS

        if v not in TRACKS:
            raise ValueError(f"unknown track; choose one of {', '.join(TRACKS)}")
        return v

    @field_validator("layout")
    @classmethod
    def _layout(cls, v: str) -> str:
        from workers.sim import LAYOUTS

        if v not in LAYOUTS:
            raise ValueError(f"unknown layout; choose one of {', '.join(LAYOUTS)}")
        return v


def _error(loc: list[str], msg: str, kind: str = "value_error") -> dict[str, Any]:
    return {"type": "error", "detail": [{"type": kind, "loc": loc, "msg": msg}]}


def _validation_error(exc: ValidationError) -> dict[str, Any]:
    detail = [
        {"type": e["type"], "loc": ["body", *map(str, e["loc"])], "msg": e["msg"]}
        for e in exc.errors(include_url=False, include_input=False)
    ]
    return {"type": "error", "detail": detail}


def _finite(v: Any) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return 0.0
    return f if math.isfinite(f) else 0.0


class DriveConnection:
    def __init__(self, websocket: WebSocket, db: Database) -> None:
        self.ws = websocket
        self.db = db
        self.session: DriveSession | None = None
        self.steering = 0.0
        self.torque = 0.0
        self.seq = 0
        self._ticker: asyncio.Task[None] | None = None
        # Every message goes through one outbox and one sender task: the 10 Hz ticks never
        # wait on a slow reader, and messages keep their order.
        self._outbox: asyncio.Queue[str] = asyncio.Queue()
        self._sender: asyncio.Task[None] | None = None

    async def send(self, msg: dict[str, Any]) -> None:
        self._outbox.put_nowait(json.dumps(msg, separators=(",", ":")))

    async def _send_loop(self) -> None:
        while True:
            text = await self._outbox.get()
            await self.ws.send_text(text)

    async def run(self) -> None:
        self._sender = asyncio.create_task(self._send_loop())
        try:
            while True:
                raw = await self.ws.receive_text()
                try:
                    msg = json.loads(raw)
                except json.JSONDecodeError:
                    await self.send(_error([], "messages are JSON objects"))
                    continue
                if not isinstance(msg, dict):
                    await self.send(_error([], "messages are JSON objects"))
                    continue
                await self.handle(msg)
        except WebSocketDisconnect:
            pass
        finally:
            await self._stop_ticker()
            if self.session is not None:
                self.session.abandon()
            self._sender.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await self._sender

    async def handle(self, msg: dict[str, Any]) -> None:
        kind = msg.get("type")
        if kind == "controls":
            self.steering = _finite(msg.get("steering"))
            self.torque = _finite(msg.get("torque"))
            self.seq = int(_finite(msg.get("seq")))
        elif kind == "start":
            await self._start(msg)
        elif kind == "go":
            await self._go()
        else:
            await self.send(_error(["body", "type"], "type is one of start, go, controls"))

    async def _start(self, msg: dict[str, Any]) -> None:
        if self.session is not None and self.session.running:
            await self.send(_error(["body", "type"], "a round is running"))
            return
        try:
            start = StartMessage.model_validate({k: v for k, v in msg.items() if k != "type"})
        except ValidationError as exc:
            await self.send(_validation_error(exc))
            return
        try:
            await anyio.to_thread.run_sync(store.check_participant, self.db, start.participant)
        except store.NameTaken as exc:
            await self.send(_error(["body", "participant"], str(exc)))
            return
        key = start.session_key or uuid.uuid4().hex
        first = await anyio.to_thread.run_sync(store.next_round, self.db, start.participant, key)
        plan = SessionPlan(
            track=start.track,
            layout=start.layout,
            layout_seed=start.layout_seed,
            practice_rounds=start.practice_rounds,
            rounds=start.rounds,
            round_length_m=start.round_length_m,
        )
        # The first simulator in a process loads its compiled kernels: about a second.
        self.session = await anyio.to_thread.run_sync(
            lambda: DriveSession(start.participant, plan, key, next_round=first)
        )
        await self.send(
            {
                "type": "ready",
                "participant": start.participant,
                "session_key": key,
                "next_round": first,
                "total_rounds": plan.total_rounds,
                "finished": self.session.finished,
                "round_length_m": self.session.round_length_m,
                "plan": {
                    "track": plan.track,
                    "layout": plan.layout,
                    "layout_seed": self.session.env.layout.seed,
                    "practice_rounds": plan.practice_rounds,
                    "rounds": plan.rounds,
                },
            }
        )

    async def _go(self) -> None:
        s = self.session
        if s is None:
            await self.send(_error(["body", "type"], "send start first"))
            return
        if s.running:
            return
        if s.finished:
            await self.send(_error(["body", "type"], "every round of this session is driven"))
            return
        self.steering = self.torque = 0.0
        state = s.start_round()
        await self.send({"type": "state", **state, "ack": self.seq, "late_ms": 0.0})
        self._ticker = asyncio.create_task(self._tick())

    async def _stop_ticker(self) -> None:
        task, self._ticker = self._ticker, None
        if task is not None and task is not asyncio.current_task():
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task

    async def _tick(self) -> None:
        s = self.session
        assert s is not None
        start = time.monotonic()
        k = 0
        while s.running:
            k += 1
            deadline = start + k * TICK_S
            delay = deadline - time.monotonic()
            if delay > 0:
                await asyncio.sleep(delay)
            late_ms = max(0.0, (time.monotonic() - deadline) * 1000.0)
            ack = self.seq
            end = s.step(self.steering, self.torque)
            await self.send(
                {"type": "state", **s.state(), "ack": ack, "late_ms": round(late_ms, 2)}
            )
            if end is not None:
                await self._finish(end)
                return

    async def _finish(self, end: Any) -> None:
        s = self.session
        assert s is not None
        try:
            drive_id = await anyio.to_thread.run_sync(store.store_round, self.db, end.drive)
        except Exception:
            # Not stored: the round counts as not driven, so the person drives it again.
            if end.completed:
                s.next_round = end.round
            await self.send(_error([], "the round could not be stored; drive it again"))
            return
        await self.send(
            {
                "type": "round_end",
                "round": end.round,
                "practice": end.practice,
                "completed": end.completed,
                "reason": end.reason,
                "drive_id": drive_id,
                "next_round": end.next_round,
                "finished": end.next_round is None,
            }
        )
