"""The viser scene: its content for a drive, an evaluation beside the human, replay."""

from __future__ import annotations

import time

import numpy as np
import pytest

from backend.drive.session import DriveSession, SessionPlan
from backend.drive.store import store_round
from backend.scene import content, loader
from backend.scene.server import SceneServer
from db.models import Drive, Evaluation, Event
from db.store import save_drive
from tests.db import fixtures
from tests.db.fixtures import make_run
from workers.sim import get_track
from workers.sim.car import CAR_LENGTH_M, CAR_WIDTH_M


def _drive(steer: float = 0.0, source_driver: str = "Pat") -> object:
    s = DriveSession(source_driver, SessionPlan("gen314", "paper17", None, 0, 1, 80.0), "k" * 8)
    s.start_round()
    while (end := s.step(steer, 0.4)) is None:
        pass
    return end.drive


# The scene reads through the store's plain queries, run on both stores elsewhere: SQLite here.
db_url = fixtures.db_url


@pytest.fixture
def scene(db):
    srv = SceneServer(db, "127.0.0.1", 0)
    yield srv
    srv.stop()


def test_drive_scene_content_and_replay(scene, db) -> None:
    rec = _drive()
    drive_id = store_round(db, rec)
    scene.show("drive", drive_id)
    road = scene.handles["road"]
    track = get_track("gen314")
    assert len(road["barricades"]) == 17
    assert np.allclose(road["barricades"][0].dimensions, (1.0, 5.4, 1.0))
    n_road = len(np.arange(0.0, track.length_m, content.STEP_M))
    assert road["road"].vertices.shape == (2 * n_road, 3)
    (traj,) = scene.handles["traj"]
    assert traj.points.shape == (len(rec) - 1, 2, 3)
    # Coloured by speed, in the scene frame (shifted to the track's middle).
    assert np.array_equal(traj.colors[:, 0], content.speed_colors(rec["V_kmh"][:-1]))
    shifted = scene.frame.shift(np.column_stack([rec["x_m"], rec["y_m"]]))
    assert np.allclose(traj.points[:, 0, :2], shifted[:-1], atol=1e-3)
    assert "band" not in scene.handles  # no GP fit on this layout yet
    # Replay: the slider spans the drive; moving it moves the car box to the drive's pose.
    assert scene.scrub.max == pytest.approx(rec["t_s"][-1])
    scene.scrub.value = 2.0
    i = int(np.searchsorted(rec["t_s"], 2.0))
    assert np.allclose(scene.car.position[:2], shifted[i], atol=1e-3)
    assert np.allclose(scene.car_body.dimensions[:2], (CAR_LENGTH_M, CAR_WIDTH_M))
    assert "D +" in scene.panel.content and "steering" in scene.panel.content
    # Play advances the time on its own.
    scene.start()
    scene._set_playing(True)  # what the Play button's click does
    t0 = float(scene.scrub.value)
    deadline = time.monotonic() + 5.0
    while float(scene.scrub.value) <= t0 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert float(scene.scrub.value) > t0


def test_evaluation_beside_the_human_with_band(scene, db) -> None:
    human = _drive(0.0, "Pat")
    agent = _drive(0.05, "agent-run")
    agent.source = "agent"
    human_id = store_round(db, human)
    run_id = make_run(db)
    with db.write() as s:
        ev = Evaluation(run_id=run_id, mode="deterministic", rounds=1)
        s.add(ev)
        s.flush()
        ev_id = ev.id
    with db.write() as s:
        save_drive(s, agent, evaluation_id=ev_id)
        ev = s.get(Evaluation, ev_id)
        ev.layout_id = s.get(Drive, human_id).layout_id
    data = loader.load(db, "run", run_id)  # a run shows its newest evaluation
    assert [g for _l, g, _r in data.drives] == ["human", "agent"]
    track = get_track("gen314")
    stations = np.arange(0.0, track.length_m, 2.0)
    data.band = loader.Band(
        stations, np.full_like(stations, 1.5), np.full_like(stations, 4.5), None, None, "test"
    )
    scene.set_data(data)
    names = sorted(h.name for h in scene.handles["traj"])
    assert names == ["/traj/agent/1", "/traj/human/0"]
    band = scene.handles["band"]
    assert band.opacity == pytest.approx(0.35)
    # The ribbon spans D from 1.5 to 4.5 m: its two edges lie 3 m apart.
    v = band.vertices
    assert np.allclose(np.hypot(*(v[0::2, :2] - v[1::2, :2]).T), 3.0, atol=1e-3)
    scene.scrub.value = 1.0
    assert "human 99 % D [+1.50, +4.50]" in scene.panel.content


def test_selection_events_are_followed(scene, db) -> None:
    drive_id = store_round(db, _drive())
    with db.write() as s:
        s.add(Event(topic="scene", data={"kind": "drive", "id": drive_id}))
    scene.start()
    deadline = time.monotonic() + 10.0
    while scene.data is None and time.monotonic() < deadline:
        time.sleep(0.1)
    assert scene.data is not None and len(scene.data.drives) == 1
    with pytest.raises(LookupError):
        loader.load(db, "evaluation", 12345)
