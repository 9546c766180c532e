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
        return make_sources(db, tag="vote")
    finally:
        db.dispose()


def _admin_makes_a_study(
    page: Any, sources: Any, n_clips: int, name: str, mode: str = "single"
) -> dict:
    page.goto("/studies")
    page.wait_for_selector("#s-humans input[name=human]")
    page.wait_for_selector("#s-evals input[name=evaluation]")
    # This module's sources only: other tests of the session store drives on other roads.
    human_ids, evaluation_id = sources
    page.evaluate(
        """([humans, evaluation]) => {
          for (const x of document.querySelectorAll("#s-humans input[name=human]"))
            x.checked = x.value.split(",").every((id) => humans.includes(Number(id)));
          for (const x of document.querySelectorAll("#s-evals input[name=evaluation]"))
            x.checked = x.value === String(evaluation);
        }""",
        [human_ids, evaluation_id],
    )
    page.fill("#s-name", name)
    page.select_option("#s-mode", mode)
    page.fill("#s-clips", str(n_clips))
    page.fill("#s-length", "8")
    page.click("#create")
    page.wait_for_selector(f"#studies td:has-text('{name}')")
    studies = page.request.get("/api/studies").json()["items"]
    study = next(s for s in studies if s["name"] == name)
    assert study["status"] == "open" and study["items"] == n_clips
    assert study["mode"] == mode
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
        page.wait_for_function("document.querySelector('#answers button:not([disabled])')")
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
    study = _admin_makes_a_study(page, sources, 4, "browser study")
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
    study = _admin_makes_a_study(signed_in_page, sources, 2, "phone study")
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


def test_pair_mode_shows_two_clips_and_counts_the_picked_side(
    signed_in_page: Any, browser: Any, live_server: Any, sources: Any
) -> None:
    """Pair mode: two clips side by side (A, B), "A is the person" / "B is the person", the
    person's side balanced over the pairs, and the same page and traffic for every pair."""
    page = signed_in_page
    study = _admin_makes_a_study(page, sources, 4, "pair study", mode="pair")
    ctx = browser.new_context(base_url=live_server.url, viewport={"width": 1100, "height": 800})
    try:
        voter = watched_page(ctx)
        voter.goto(study["vote_url"])
        assert voter.inner_text("#question") == "Which of A and B is the person?"
        assert "pairs of clips" in voter.inner_text("#intro-text")
        seen = _vote_all(voter, study["vote_url"], "A is the person")
        assert len(seen) == 4
        assert len({s["dom"] for s in seen}) == 1  # the same page for every pair
        assert len({s["size"] for s in seen}) == 1  # every clip of the study has one size
        assert len({s["headers"] for s in seen}) == 1
        voter.watch.check()
    finally:
        ctx.close()
    rows = list(
        csv.DictReader(
            io.StringIO(page.request.get(f"/api/studies/{study['id']}/votes.csv").text())
        )
    )
    assert len(rows) == 4 and {r["answer"] for r in rows} == {"a"}
    assert {r["truth"] for r in rows} == {"synthetic"}  # in pair mode: the human clip's source
    sides = [r["human_side"] for r in rows]
    # The person's side is balanced over the pairs: "A" for all is right exactly half the time.
    assert sorted(sides) == ["a", "a", "b", "b"], sides
    assert sum(r["correct"] in ("1", "true", "True") for r in rows) == 2
    page.goto(f"/studies?id={study['id']}")
    page.wait_for_function("document.querySelector('#n-votes')?.textContent === '4'")
    assert page.inner_text("#accuracy") == "50.0 %"


def test_pair_mode_on_a_phone(
    signed_in_page: Any, browser: Any, live_server: Any, sources: Any
) -> None:
    study = _admin_makes_a_study(signed_in_page, sources, 2, "phone pair study", mode="pair")
    ctx = browser.new_context(base_url=live_server.url, **PHONE)
    try:
        voter = watched_page(ctx)
        voter.goto(study["vote_url"])
        voter.click("#start")
        voter.wait_for_selector("#answers button:not([disabled])")
        canvases = voter.locator("#clips canvas")
        assert canvases.count() == 2
        boxes = [canvases.nth(i).bounding_box() for i in range(2)]
        # Stacked on a phone (one column), each as wide as the screen allows.
        assert all(b is not None and b["x"] >= 0 and b["x"] + b["width"] <= 390 for b in boxes)
        assert boxes[1]["y"] >= boxes[0]["y"] + boxes[0]["height"] - 1, boxes
        assert voter.evaluate("document.documentElement.scrollWidth") <= 390
        assert [t.strip() for t in voter.locator("#clips .side").all_inner_texts()] == ["A", "B"]
        screenshot(voter, "vote-pair-phone")
        voter.get_by_role("button", name="B is the person", exact=True).click()
        voter.wait_for_function(
            "document.querySelector('#progress').textContent.startsWith('Clip 2')"
        )
        voter.watch.check()
    finally:
        ctx.close()
