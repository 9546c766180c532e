"""Every page fits its screen: no side scrolling on a laptop (1280x800) on any main page, and
none on a phone (390x844) on the overview and the public voting page (issue 12's voters use
phones). The pages hold data (a run with curves, a study), because empty pages hide overflow.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import httpx
import pytest

from db import open_database
from db.metrics import record
from db.models import Experiment, Run
from tests.backend.study_data import make_sources
from tests.browser.conftest import LiveServer, screenshot, watched_page

LAPTOP = {"width": 1280, "height": 800}
PHONE = {"viewport": {"width": 390, "height": 844}, "is_mobile": True, "has_touch": True}
MAIN_PAGES = ["/overview", "/new", "/compare?runs={run}", "/human", "/demos", "/drive",
              "/studies", "/reports", "/run?id={run}"]  # fmt: skip

# What sticks out past the right edge (the widest few), for the failure message.
OVERFLOW = """() => {
  const w = window.innerWidth;
  const out = [];
  for (const e of document.querySelectorAll('body *')) {
    const r = e.getBoundingClientRect();
    if (r.width > 0 && r.right > w + 1 && getComputedStyle(e).position !== 'fixed')
      out.push(`${e.tagName.toLowerCase()}${e.id ? '#' + e.id : ''}.${e.className}`.slice(0, 80)
               + ` right=${Math.round(r.right)}`);
  }
  // A table wider than its box scrolls inside it: on a laptop that is side scrolling too.
  const tables = [...document.querySelectorAll('.table-scroll')]
    .filter((b) => b.scrollWidth > b.clientWidth + 1)
    .map((b) => `${b.closest('section')?.id || b.parentElement.id || '?'}: `
                + `${b.scrollWidth} > ${b.clientWidth}`);
  return {scroll: document.documentElement.scrollWidth, inner: w, tables, out: out.slice(0, 8)};
}"""


@pytest.fixture(scope="module")
def data(live_server: LiveServer) -> dict[str, Any]:
    """A run with a few curves and an open study: pages with tables, charts and clips."""
    db = open_database(f"sqlite:///{live_server.home / 'drivelab.db'}", migrate=False)
    try:
        humans, evaluation = make_sources(db, humans=2, agent_rounds=2, seconds=60.0, tag="layout")
        with db.write() as s:
            exp = Experiment(name="layout-test-experiment-with-a-rather-long-name")
            s.add(exp)
            s.flush()
            run = Run(
                experiment_id=exp.id,
                name="layout-run-with-a-long-name-0123456789",
                config={"total_steps": 10_000},
                status="running",
                last_step=0,
            )
            s.add(run)
            s.flush()
            run_id = int(run.id)
        for k in range(1, 21):
            with db.write() as s:
                record(s, run_id, k * 500, {"charts/SPS": 900.0 + k, "charts/episodic_return": k,
                                            "losses/value_loss": 1.0 / k})  # fmt: skip
    finally:
        db.dispose()
    with httpx.Client(
        base_url=live_server.url,
        headers={"Authorization": f"Bearer {live_server.token}"},
        timeout=60,
    ) as api:
        study_in = {"name": "layout study", "mode": "single", "clip_length_s": 8, "n_clips": 2,
                    "human_drive_ids": humans, "evaluation_ids": [evaluation],
                    "open_when_built": True}  # fmt: skip
        r = api.post("/api/studies", json=study_in)
        assert r.status_code == 201, r.text
        study = r.json()
    return {"run": run_id, "vote_url": study["vote_url"]}


def _context(browser: Any, live_server: LiveServer, **options: Any) -> Any:
    """A signed-in context; the embedded 3D view (tested in test_scene.py) is a blank page."""
    context = browser.new_context(base_url=live_server.url, **options)
    context.route(
        f"http://127.0.0.1:{live_server.scene_port}/**",
        lambda route: route.fulfill(status=200, content_type="text/html", body="<!doctype html>"),
    )
    assert context.request.post("/api/session", data={"token": live_server.token}).status == 200
    return context


@pytest.fixture(scope="module")
def laptop(browser: Any, live_server: LiveServer) -> Iterator[Any]:
    context = _context(browser, live_server, viewport=LAPTOP)
    try:
        yield context
    finally:
        context.close()


@pytest.fixture(scope="module")
def phone(browser: Any, live_server: LiveServer) -> Iterator[Any]:
    context = _context(browser, live_server, **PHONE)
    try:
        yield context
    finally:
        context.close()


def _fits(page: Any, width: int) -> None:
    found = page.evaluate(OVERFLOW)
    assert found["scroll"] <= width and not found["tables"], f"{page.url}: {found}"


@pytest.mark.parametrize("path", MAIN_PAGES)
def test_main_pages_fit_a_laptop_screen(laptop: Any, data: dict[str, Any], path: str) -> None:
    page = watched_page(laptop)
    try:
        page.goto(path.format(run=data["run"]))
        page.wait_for_selector("body[data-ready]")
        page.wait_for_timeout(300)  # charts and tables size themselves after the first paint
        _fits(page, LAPTOP["width"])
        page.watch.check()
    finally:
        page.close()


def test_overview_fits_a_phone(phone: Any, data: dict[str, Any]) -> None:
    page = watched_page(phone)
    try:
        page.goto("/overview")
        page.wait_for_selector("body[data-ready]")
        page.wait_for_selector("#runs table")
        _fits(page, 390)
        # The runs table turns into labelled blocks: the run's name is readable, not cut.
        name = page.locator(f"#runs tr[data-key='{data['run']}'] td").first.bounding_box()
        assert name is not None and name["x"] >= 0 and name["x"] + name["width"] <= 390
        screenshot(page, "overview-phone")
        page.watch.check()
    finally:
        page.close()


def test_voting_page_fits_a_phone(browser: Any, live_server: LiveServer, data: dict) -> None:
    context = browser.new_context(base_url=live_server.url, **PHONE)  # a voter: no session
    try:
        page = watched_page(context)
        page.goto(data["vote_url"])
        page.wait_for_selector("#start:visible")
        _fits(page, 390)
        page.click("#start")
        page.wait_for_selector("#answers button:not([disabled])")
        _fits(page, 390)
        page.watch.check()
    finally:
        context.close()
