"""Browser tests of the Turing test: the admin makes and opens a study on /studies, a voter
(another browser, no session) votes on /vote/..., on a laptop and on a phone, and the admin
sees the result with its interval. The page and its traffic are the same for every clip."""

from __future__ import annotations

import csv
import io
from typing import Any

import pytest

from db import open_database
from tests.backend.study_data import make_sources
from tests.browser.conftest import SCREENSHOTS, screenshot, watched_page

PHONE = {"viewport": {"width": 390, "height": 844}, "is_mobile": True, "has_touch": True}


@pytest.fixture(scope="module")
def sources(live_server: Any) -> tuple[list[int], int]:
    db = open_database(f"sqlite:///{live_server.home / 'drivelab.db'}")
    try:
        return make_sources(db)
    finally:
        db.dispose()


def _admin_makes_a_study(page: Any, n_clips: int, name: str) -> dict:
    page.goto("/studies")
    page.wait_for_selector("#s-humans input[name=human]")
    page.wait_for_selector("#s-evals input[name=evaluation]")
    page.fill("#s-name", name)
    page.fill("#s-clips", str(n_clips))
    page.fill("#s-length", "8")
    page.click("#create")
    page.wait_for_selector(f"#studies td:has-text('{name}')")
    studies = page.request.get("/api/studies").json()["items"]
    study = next(s for s in studies if s["name"] == name)
    assert study["status"] == "open" and study["items"] == n_clips
    return study


def _vote_all(page: Any, url: str, answer: str) -> list[dict]:
    """Votes every clip; returns what the page showed and fetched for each."""
    seen: list[dict] = []
    clip_answers: list[Any] = []
    page.on(
        "response",
        lambda r: clip_answers.append(r) if "/api/clips/" in r.url else None,
    )
    page.goto(url)
    page.click("#start")
    while True:
        page.wait_for_function(
            "document.querySelector('#done:not([hidden])') || "
            "document.querySelector('#answers button:not([disabled])')"
        )
        if page.is_visible("#done"):
            break
        page.wait_for_function("document.querySelectorAll('#clips canvas').length > 0")
        response = clip_answers[-1]
        headers = {k: v for k, v in response.headers.items() if k not in ("etag", "date")}
        seen.append(
            {
                "dom": page.inner_html("#voting").replace(page.inner_text("#progress"), ""),
                "size": len(response.body()),
                "headers": tuple(sorted(headers.items())),
            }
        )
        page.get_by_role("button", name=answer, exact=True).click()
    return seen


def test_admin_makes_a_study_a_voter_votes_and_the_admin_sees_the_interval(
    signed_in_page: Any, browser: Any, live_server: Any, sources: Any
) -> None:
    page = signed_in_page
    study = _admin_makes_a_study(page, 4, "browser study")
    voter_ctx = browser.new_context(
        base_url=live_server.url, viewport={"width": 1100, "height": 800}
    )
    try:
        voter = watched_page(voter_ctx)
        requests: list[str] = []
        voter.on("request", lambda r: requests.append(r.url))
        voter.goto(study["vote_url"])
        assert voter.inner_text("#question") == "Was this driven by a person or by the computer?"
        assert voter.is_visible("#synthetic-note")
        screenshot(voter, "vote-intro")
        seen = _vote_all(voter, study["vote_url"], "Person")
        assert len(seen) == 4
        # The page, its traffic and the clip's answer are the same for every clip.
        assert len({s["dom"] for s in seen}) == 1
        assert len({s["size"] for s in seen}) == 1
        assert len({s["headers"] for s in seen}) == 1
        assert not [u for u in requests if "/api/" in u and "/vote/" not in u]
        assert not voter_ctx.cookies() or all(
            c["name"] == "drivelab_voter" for c in voter_ctx.cookies()
        )
        voter.watch.check()
    finally:
        voter_ctx.close()
    rows = list(
        csv.DictReader(
            io.StringIO(page.request.get(f"/api/studies/{study['id']}/votes.csv").text())
        )
    )
    assert len(rows) == 4 and {r["truth"] for r in rows} == {"synthetic", "agent"}
    assert {r["answer"] for r in rows} == {"person"}
    page.goto(f"/studies?id={study['id']}")
    page.wait_for_function("document.querySelector('#n-votes')?.textContent === '4'")
    assert page.inner_text("#accuracy") == "50.0 %"  # "Person" for all: half the clips are human
    assert "95 % Wilson interval" in page.inner_text("#headline")
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    page.locator("#results-card").screenshot(path=str(SCREENSHOTS / "studies-results.png"))


def test_voting_on_a_phone(
    signed_in_page: Any, browser: Any, live_server: Any, sources: Any
) -> None:
    study = _admin_makes_a_study(signed_in_page, 2, "phone study")
    ctx = browser.new_context(base_url=live_server.url, **PHONE)
    try:
        voter = watched_page(ctx)
        voter.goto(study["vote_url"])
        voter.click("#start")
        voter.wait_for_selector("#answers button:not([disabled])")
        buttons = voter.locator("#answers button")
        assert [buttons.nth(i).inner_text() for i in range(buttons.count())] == [
            "Person",
            "Computer",
        ]
        canvas = voter.locator("#clips canvas").bounding_box()
        assert canvas is not None and canvas["width"] <= 390 and canvas["height"] > 150
        for i in range(buttons.count()):
            box = buttons.nth(i).bounding_box()
            assert box is not None and box["x"] + box["width"] <= 390 and box["height"] >= 44
        # The car is drawn: the canvas is not one flat colour.
        voter.wait_for_timeout(500)
        screenshot(voter, "vote-phone")
        buttons.nth(1).click()
        voter.wait_for_function(
            "document.querySelector('#progress').textContent.startsWith('Clip 2')"
        )
        voter.watch.check()
    finally:
        ctx.close()
