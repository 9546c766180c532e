"""The drive page in Chromium: keyboard rounds with a crash, a dropped connection, a gamepad."""

from __future__ import annotations

import sqlite3
from typing import Any

import httpx
import numpy as np

from tests.browser.conftest import screenshot

SHORT = "track=gen314&layout=paper17&round_length_m=60"
END_TIMEOUT_MS = 30_000


def _api(live_server: Any, path: str, **params: Any) -> Any:
    r = httpx.get(
        f"{live_server.url}{path}",
        params=params,
        headers={"Authorization": f"Bearer {live_server.token}"},
        timeout=10,
    )
    r.raise_for_status()
    return r.json()


def _start(page: Any, live_server: Any, name: str, query: str) -> None:
    page.goto(f"{live_server.url}/drive?{query}")
    page.wait_for_selector("body[data-ready=true]")
    page.get_by_label("Participant name").fill(name)
    page.get_by_role("button", name="Start").click()
    # The first session of a server imports the simulator there: seconds on a busy machine.
    page.wait_for_selector("#go:visible", timeout=60_000)


def _round(page: Any, hold: list[str], expect: str) -> None:
    """Drive one round holding `hold` keys until the overlay says `expect`."""
    page.keyboard.press("Enter")
    page.wait_for_function("window.driveStats.states > 2")
    for k in hold:
        page.keyboard.down(k)
    try:
        page.wait_for_selector(f"#overlay-text:has-text('{expect}')", timeout=END_TIMEOUT_MS)
    except Exception:
        print("overlay:", page.inner_text("#overlay"))
        raise
    for k in hold:
        page.keyboard.up(k)


def test_keyboard_rounds_crash_and_dropped_connection(signed_in_page, live_server) -> None:
    page = signed_in_page
    name = "Kim Keys"
    _start(page, live_server, name, f"{SHORT}&practice_rounds=1&rounds=1")
    assert "Keep to the right lane" in page.inner_text("#instructions")
    # Practice round 1: steer hard left, off the road: the attempt is stored, the round restarts.
    _round(page, ["ArrowLeft"], "round 1 starts again")
    # Practice round 1 again, then it is done.
    _round(page, ["ArrowUp"], "Round 1 done")
    page.wait_for_function("window.driveStats.latencies_ms.length > 0")
    screenshot(page, "drive-round-done", full_page=False)
    # Round 2 (recorded): the line drops mid-round; the page reconnects, round 2 is next.
    page.keyboard.press("Enter")
    page.wait_for_function("window.driveStats.states > 30")
    page.evaluate("window.dropConnection()")
    page.wait_for_selector("#overlay-text:has-text('Welcome back')", timeout=20_000)
    _round(page, ["ArrowUp"], "All 2 rounds driven")
    drives = _api(live_server, "/api/drives", driver=name, source="person")["items"]
    assert [(d["round"], d["practice"]) for d in drives] == [(1, True), (1, True), (2, False)]
    for d in drives[1:]:
        cols = _api(live_server, f"/api/drives/{d['id']}/samples")["columns"]
        assert np.allclose(np.diff(cols["t_s"]), 0.1)
        assert cols["s_m"][-1] >= 60.0
    with sqlite3.connect(live_server.home / "drivelab.db") as con:
        # This person's first attempt (other tests of the session store drives too)
        (meta,) = con.execute("SELECT meta FROM drives WHERE id = ?", (drives[0]["id"],)).fetchone()
    assert '"attempt_of": "1"' in meta or '"attempt_of":"1"' in meta
    assert "off_road" in meta or "wrong_way" in meta
    # Ramped steering: on its way to full lock the steering passed values in between.
    crash = _api(live_server, f"/api/drives/{drives[0]['id']}/samples")["columns"]["steering"]
    assert max(crash) > 0.9 and any(0.05 < v < 0.95 for v in crash)
    participants = _api(live_server, "/api/drive/choices")["participants"]
    assert name in participants


PAD_SCRIPT = """
window.__pad = { axes: [0, 0, 0, 0], buttons: Array.from({length: 17}, () => 0) };
navigator.getGamepads = () => [{
  id: "Test Wheel (simulated)", index: 0, connected: true, mapping: "standard",
  axes: window.__pad.axes,
  buttons: window.__pad.buttons.map((v) => ({ value: v, pressed: v > 0.5 })),
}];
"""


def test_simulated_gamepad_calibrates_and_drives(signed_in_page, live_server) -> None:
    page = signed_in_page
    page.add_init_script(PAD_SCRIPT)
    _start(page, live_server, "Gail Pad", f"{SHORT}&practice_rounds=0&rounds=1")
    page.select_option("#input-source", "0")
    # Calibrate: centre, left (axis 0 -> -1), right (+1), throttle on button 7, brake on 6.
    page.click("#calibrate")
    moves = [
        "",
        "__pad.axes[0] = -1",
        "__pad.axes[0] = 1",
        "__pad.axes[0] = 0",
        "__pad.buttons[7] = 1",
        "__pad.buttons[7] = 0",
        "__pad.buttons[6] = 1",
    ]
    for js in moves:
        if js:
            page.evaluate(js)
        page.click("#calibration-next")
    page.evaluate("__pad.buttons[6] = 0")
    assert "Calibrated" in page.inner_text("#pad-status")
    stored = page.evaluate("localStorage.getItem('drivelab.gamepad.v1:Test Wheel (simulated)')")
    assert '"index":0' in stored and '"kind":"button","index":7' in stored
    # Slightly left (axis at -0.1 = 10 % of full left) and some throttle: the input shows it.
    page.evaluate("__pad.axes[0] = -0.1; __pad.buttons[7] = 0.6")
    page.wait_for_function("document.getElementById('input-steering').textContent === '+0.10'")
    page.click("#go")
    page.wait_for_selector("#overlay-text:has-text('All 1 rounds driven')", timeout=END_TIMEOUT_MS)
    (drive,) = _api(live_server, "/api/drives", driver="Gail Pad")["items"]
    cols = _api(live_server, f"/api/drives/{drive['id']}/samples")["columns"]
    assert not drive["practice"] and drive["round"] == 1
    # The first ticks may run before the page's first controls arrive (a slow frame).
    assert np.allclose(cols["steering"][5:], 0.1, atol=1e-6)
    assert np.allclose(cols["torque"][5:], 0.6, atol=1e-6)
