"""Live driving sessions: the protocol, the stored rounds, a dropped connection, auth."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest
from starlette.websockets import WebSocketDisconnect

from backend.drive.session import DriveSession, SessionPlan
from db.models import Drive as DriveRow
from db.store import find_drives, load_drive
from tests.backend.conftest import TOKEN

SHORT_M = 30.0  # shortest round a session may ask for: 1.8 s at the start speed


def _drive_until_end(ws: Any, steering: float, torque: float = 0.3) -> dict[str, Any]:
    """Send the same controls every tick until the round ends; returns round_end."""
    seq = 0
    states = 0
    while True:
        msg = json.loads(ws.receive_text())
        if msg["type"] == "state":
            states += 1
            seq += 1
            ws.send_text(json.dumps({"type": "controls", "steering": steering,
                                     "torque": torque, "seq": seq}))  # fmt: skip
        elif msg["type"] == "round_end":
            msg["states"] = states
            return msg
        else:
            raise AssertionError(msg)


def _start(ws: Any, **extra: Any) -> dict[str, Any]:
    body = {"type": "start", "participant": "Ada Test", "track": "gen314", "layout": "paper17",
            "practice_rounds": 1, "rounds": 1, "round_length_m": SHORT_M, **extra}  # fmt: skip
    ws.send_text(json.dumps(body))
    msg = json.loads(ws.receive_text())
    assert msg["type"] == "ready", msg
    return msg


def test_session_rounds_and_crash_attempts() -> None:
    s = DriveSession("P", SessionPlan("gen314", "paper17", None, 1, 1, SHORT_M), "k" * 8)
    first = s.start_round()
    assert first["round"] == 1 and first["practice"] and first["t"] == 0.0
    end = None
    while end is None:
        end = s.step(1.0, 0.5)  # full left: off the road
    assert not end.completed and end.practice and end.reason in ("off_road", "wrong_way")
    assert end.drive.meta["attempt_of"] == "1" and end.next_round == 1
    s.start_round()
    while (end := s.step(0.0, 0.2)) is None:
        pass
    assert end.completed and end.practice and end.round == 1 and end.next_round == 2
    s.start_round()
    while (end := s.step(0.0, 0.2)) is None:
        pass
    assert end.completed and not end.practice and end.round == 2 and end.next_round is None
    t = end.drive["t_s"]
    assert np.allclose(np.diff(t), 0.1) and end.drive["s_m"][-1] >= SHORT_M
    assert end.drive.source == "person" and s.finished


def test_drive_over_websocket_stores_rounds_and_resumes(client, db) -> None:
    with client.websocket_connect("/ws/drive") as ws:
        ready = _start(ws)
        key = ready["session_key"]
        assert ready["next_round"] == 1 and ready["total_rounds"] == 2
        ws.send_text(json.dumps({"type": "go"}))
        crash = _drive_until_end(ws, steering=1.0)
        assert crash["practice"] and not crash["completed"] and crash["round"] == 1
        ws.send_text(json.dumps({"type": "go"}))
        done = _drive_until_end(ws, steering=0.0)
        assert done["completed"] and done["practice"] and done["next_round"] == 2
        ws.send_text(json.dumps({"type": "go"}))
        json.loads(ws.receive_text())  # round 2 runs; the connection drops mid-round
    with db.read() as s:
        rows = find_drives(s, driver="Ada Test", include_practice=True)
        assert [(r.round, r.practice, r.source) for r in rows] == [
            (1, True, "person"),
            (1, True, "person"),
        ]
        rec = load_drive(s, rows[1])
        assert np.allclose(np.diff(rec["t_s"]), 0.1) and rec.meta["completed"] == "true"
        assert rec["V_kmh"][0] == pytest.approx(60.0)
    # The same browser comes back: the finished round stays, round 2 is next.
    with client.websocket_connect("/ws/drive") as ws:
        again = _start(ws, session_key=key)
        assert again["next_round"] == 2 and again["session_key"] == key
        ws.send_text(json.dumps({"type": "go"}))
        last = _drive_until_end(ws, steering=0.0)
        assert last["completed"] and not last["practice"] and last["finished"]
    with db.read() as s:
        recorded = find_drives(s, driver="Ada Test", source="person")
        assert [(r.round, r.practice) for r in recorded] == [(2, False)]
        assert s.get(DriveRow, last["drive_id"]) is not None


def test_bad_start_names_the_field_and_synthetic_names_are_refused(client, db) -> None:
    with client.websocket_connect("/ws/drive") as ws:
        ws.send_text(json.dumps({"type": "start", "participant": "", "layout": "nope"}))
        err = json.loads(ws.receive_text())
        locs = {tuple(d["loc"]) for d in err["detail"]}
        assert err["type"] == "error" and ("body", "participant") in locs
        assert ("body", "layout") in locs
        ws.send_text("not json")
        assert json.loads(ws.receive_text())["type"] == "error"
    from db.store import get_or_create_driver

    with db.write() as s:
        get_or_create_driver(s, "synthetic-1", "synthetic")
    with client.websocket_connect("/ws/drive") as ws:
        ws.send_text(json.dumps({"type": "start", "participant": "synthetic-1"}))
        err = json.loads(ws.receive_text())
        assert err["detail"][0]["loc"] == ["body", "participant"]


def test_websocket_needs_the_token_or_a_session(anon) -> None:
    with pytest.raises(WebSocketDisconnect), anon.websocket_connect("/ws/drive") as ws:
        ws.receive_text()
    with anon.websocket_connect("/ws/drive", headers={"Authorization": f"Bearer {TOKEN}"}) as ws:
        ws.send_text(json.dumps({"type": "go"}))
        assert json.loads(ws.receive_text())["type"] == "error"


def test_scene_selection_is_an_event(client, db) -> None:
    s = DriveSession("Sel", SessionPlan("gen314", "none", None, 0, 1, SHORT_M), "k" * 8)
    s.start_round()
    while (end := s.step(0.0, 0.0)) is None:
        pass
    from backend.drive.store import store_round

    drive_id = store_round(db, end.drive)
    r = client.post("/api/scene/selection", json={"kind": "drive", "id": drive_id})
    assert r.status_code == 200 and r.json()["event_id"] >= 1
    assert client.get("/api/scene").json()["selection"] == {"kind": "drive", "id": drive_id}
    missing = client.post("/api/scene/selection", json={"kind": "run", "id": 999})
    assert missing.status_code == 404 and missing.json()["detail"][0]["loc"] == ["body", "id"]
    bad = client.post("/api/scene/selection", json={"kind": "car", "id": 1})
    assert bad.status_code == 422


def test_gp_fit_on_person_drives_only(tmp_path, monkeypatch) -> None:
    """`people_only`: the steadiest person of the place becomes its expert and is fitted.

    On SQLite only: the job's SQL is the store's, which the tests above run on both stores."""
    import threading

    from db import open_database
    from tests.db.fixtures import _sqlite_url

    db = open_database(_sqlite_url(tmp_path, monkeypatch))

    from sqlalchemy import select

    from backend.crud import create_job
    from backend.drive.store import store_round
    from db.models import Driver, GPFit, Job
    from workers.runner.local import WorkerSettings, worker_loop

    for name, wobble in (("Steady", 0.03), ("Wobbly", 0.25)):
        s = DriveSession(name, SessionPlan("gen314", "none", None, 0, 2, 60.0), "k" * 8)
        for _ in range(2):
            s.start_round()
            k = 0
            while (end := s.step(wobble * np.sin(k / 3.0), 0.2)) is None:
                k += 1
            store_round(db, end.drive)
    with db.write() as s:
        create_job(s, "gp-fit", {"track": "gen314", "layout": "none", "people_only": True})
    fast = WorkerSettings(exit_when_idle=True, poll_s=0.05, tick_s=0.05, heartbeat_s=0.3)
    worker_loop(db, "t", threading.Event(), fast)
    with db.read() as s:
        job = s.scalar(select(Job))
        assert job.status == "succeeded", job.error
        fit = s.scalar(select(GPFit))
        assert fit.source == "person" and len(fit.drive_ids) == 2
        steady = s.scalar(select(Driver).where(Driver.name == "Steady"))
        assert fit.driver_id == steady.id and steady.expert
    db.dispose()
