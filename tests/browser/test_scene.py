"""The viser 3D view embedded in the run page: it connects, draws, and follows the choice."""

from __future__ import annotations

import io
from typing import Any

import numpy as np
import pytest
from PIL import Image

from backend.drive.session import DriveSession, SessionPlan
from db import open_database
from db.models import Evaluation, Experiment, Run
from db.store import save_drive
from tests.browser.conftest import SCREENSHOTS


def _evaluated_run(home: Any) -> int:
    """A run with one evaluation: an agent's round beside a person's, written directly."""
    db = open_database(f"sqlite:///{home / 'drivelab.db'}", migrate=False)
    try:
        drives = []
        for name, steer in (("Sam Scene", 0.0), ("agent", 0.04)):
            s = DriveSession(name, SessionPlan("gen314", "paper17", None, 0, 1, 120.0), "k" * 8)
            s.start_round()
            while (end := s.step(steer, 0.5)) is None:
                pass
            drives.append(end.drive)
        drives[1].source = "agent"
        with db.write() as s:
            exp = Experiment(name="scene-test")
            s.add(exp)
            s.flush()
            run = Run(
                experiment_id=exp.id,
                name="scene-run",
                config={"total_steps": 2048},
                status="succeeded",
            )
            s.add(run)
            s.flush()
            human = save_drive(s, drives[0])
            ev = Evaluation(
                run_id=run.id, mode="deterministic", rounds=1, layout_id=human.layout_id
            )
            s.add(ev)
            s.flush()
            save_drive(s, drives[1], run_id=run.id, evaluation_id=ev.id)
            return run.id
    finally:
        db.dispose()


# The viser client (a React app drawing with three.js) in software WebGL (SwiftShader) is
# the slow part: its first frame took 30-60 s on the loaded 2-core machine. Each wait below
# is bounded (VIEW_TIMEOUT_MS), and the test is slow-marked by its measured time (README,
# "The 3D view and the drive page").
VIEW_TIMEOUT_MS = 150_000


@pytest.mark.slow
def test_embedded_view_connects_draws_and_follows(signed_in_page, live_server) -> None:
    run_id = _evaluated_run(live_server.home)
    page = signed_in_page
    page.set_viewport_size({"width": 800, "height": 600})  # software WebGL pays per pixel
    page.goto(f"{live_server.url}/run?id={run_id}")
    frame_el = page.wait_for_selector("#scene-view iframe", timeout=20_000)
    assert frame_el.get_attribute("src") == f"http://127.0.0.1:{live_server.scene_port}/"
    frame_el.scroll_into_view_if_needed()  # the page loads the view lazily, once in sight
    frame = frame_el.content_frame()
    # The scene server's client-connect callback counts the viewer in its panel.
    frame.wait_for_selector("text=viewers: 1", timeout=VIEW_TIMEOUT_MS)
    # The run's newest evaluation is loaded: the person and the agent, side by side.
    frame.wait_for_selector("text=evaluation", timeout=VIEW_TIMEOUT_MS)
    frame.wait_for_selector("text=2 drive(s)", timeout=VIEW_TIMEOUT_MS)
    # Drawn: the viser canvas exists and has a size (its WebGL context is up).
    frame.wait_for_function(
        "() => [...document.querySelectorAll('canvas')].some((c) => c.width > 100)",
        timeout=VIEW_TIMEOUT_MS,
    )
    page.wait_for_timeout(1500)  # a few frames of software WebGL
    frame_el.scroll_into_view_if_needed()
    png = page.screenshot(clip=frame_el.bounding_box(), timeout=120_000)
    pixels = np.asarray(Image.open(io.BytesIO(png)).convert("L"), dtype=np.float64)
    assert pixels.std() > 8.0, "the 3D view is blank"
    (SCREENSHOTS / "scene-run.png").parent.mkdir(parents=True, exist_ok=True)
    (SCREENSHOTS / "scene-run.png").write_bytes(png)
