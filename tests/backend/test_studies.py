"""Studies, admin side: statistics against scipy, building, status, results, CSV, auth."""

from __future__ import annotations

import csv
import io
import json
import re
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from scipy import stats as sps

from backend.app import create_app
from backend.settings import Settings
from backend.studies import stats
from backend.studies.limits import Limiter, VoteLimits
from db.studies import StudyClip
from tests.backend.study_data import make_sources

TOKEN = "study-token-0123456789abcdef"
AUTH = {"Authorization": f"Bearer {TOKEN}"}


# -- statistics against scipy ------------------------------------------------------------

KNOWN = [(0, 1), (1, 1), (7, 20), (10, 20), (13, 20), (40, 100), (55, 100), (213, 400), (0, 30)]


@pytest.mark.parametrize(("k", "n"), KNOWN)
def test_wilson_and_binomial_match_scipy(k: int, n: int) -> None:
    ref = sps.binomtest(k, n, 0.5)
    low, high = stats.wilson_interval(k, n)
    ci = ref.proportion_ci(confidence_level=0.95, method="wilson")
    assert low == pytest.approx(ci.low, abs=1e-12)
    assert high == pytest.approx(ci.high, abs=1e-12)
    assert stats.binomial_p_value(k, n) == pytest.approx(ref.pvalue, rel=1e-9, abs=1e-15)


def test_d_prime_and_criterion_match_scipy() -> None:
    hits, n_s, fas, n_n = 30, 40, 12, 40
    d, c = stats.d_prime(hits, n_s, fas, n_n)
    h, f = (hits + 0.5) / (n_s + 1), (fas + 0.5) / (n_n + 1)
    assert d == pytest.approx(sps.norm.ppf(h) - sps.norm.ppf(f), abs=1e-9)
    assert c == pytest.approx(-(sps.norm.ppf(h) + sps.norm.ppf(f)) / 2, abs=1e-9)
    # A perfect voter stays finite; no noise trials gives no d'.
    assert stats.d_prime(10, 10, 0, 10)[0] is not None
    assert stats.d_prime(3, 5, 0, 0) == (None, None)


def test_no_data_is_no_evidence() -> None:
    s = stats.summarise(0, 0)
    assert (s.accuracy, s.ci_low, s.ci_high, s.p_value) == (None, 0.0, 1.0, 1.0)


# -- the service -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[TestClient, list[int], int]]:
    home: Path = tmp_path_factory.mktemp("studies")
    app = create_app(Settings(db_url=f"sqlite:///{home / 'drivelab.db'}", admin_token=TOKEN))
    app.state.vote_limits = VoteLimits(Limiter(0), Limiter(0), Limiter(0))
    humans, ev = make_sources(app.state.db)
    with TestClient(app) as c:
        yield c, humans, ev


def _make(c: TestClient, humans: list[int], ev: int, **kw: object) -> dict:
    body = {"name": "t", "human_drive_ids": humans, "evaluation_ids": [ev], **kw}
    r = c.post("/api/studies", json=body, headers=AUTH)
    assert r.status_code == 201, r.text
    return r.json()


def test_create_builds_balanced_clips_of_one_size(served) -> None:
    c, humans, ev = served
    st = _make(c, humans, ev, n_clips=12)
    assert st["status"] == "draft" and st["build_status"] == "ready" and st["items"] == 12
    assert st["human_truths"] == ["synthetic"]
    assert st["vote_url"].startswith("http") and "/vote/" in st["vote_url"]
    db = c.app.state.db
    from sqlalchemy import select

    with db.read() as s:
        clips = s.scalars(select(StudyClip).where(StudyClip.study_id == st["id"])).all()
        sizes = {len(x.payload) for x in clips}
        keys = {tuple(json.loads(x.payload)) for x in clips}
        by_stretch: dict[int, list[str]] = {}
        for x in clips:
            by_stretch.setdefault(x.stretch, []).append(x.truth)
    assert len(sizes) == 1 and len(keys) == 1
    # The same stretches for both: every stretch holds as many human as agent clips.
    for truths in by_stretch.values():
        assert truths.count("agent") * 2 == len(truths)


def test_bad_inputs_are_422_naming_the_field_and_write_nothing(served) -> None:
    c, humans, ev = served
    before = c.get("/api/studies", headers=AUTH).json()["total"]
    r = c.post(
        "/api/studies",
        json={"name": "x", "human_drive_ids": humans, "evaluation_ids": [ev], "stretches_m": [320]},
        headers=AUTH,
    )
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "stretches_m"]
    assert "barricade" in r.json()["detail"][0]["msg"]
    r = c.post(
        "/api/studies",
        json={"name": "x", "human_drive_ids": [999999], "evaluation_ids": [ev]},
        headers=AUTH,
    )
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "human_drive_ids"]
    agent_drive = humans[-1] + 1  # an agent drive is not a human one
    r = c.post(
        "/api/studies",
        json={"name": "x", "human_drive_ids": [agent_drive], "evaluation_ids": [ev]},
        headers=AUTH,
    )
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "human_drive_ids"]
    # An id beyond SQLite's 64-bit integers (found by the fuzz test: it was a 500).
    r = c.post(
        "/api/studies",
        json={"name": "x", "human_drive_ids": [2**63], "evaluation_ids": [ev]},
        headers=AUTH,
    )
    assert r.status_code == 422 and r.json()["detail"][0]["loc"][:2] == ["body", "human_drive_ids"]
    assert c.get("/api/studies", headers=AUTH).json()["total"] == before


def test_status_flow_results_and_csv(served) -> None:
    c, humans, ev = served
    st = _make(c, humans, ev, n_clips=4, show_labels=True)
    sid, slug = st["id"], st["vote_url"].rsplit("/", 1)[1]
    assert c.get(f"/vote/{slug}/api/study").status_code == 404  # a draft is not public
    assert c.post(f"/api/studies/{sid}/pause", headers=AUTH).status_code == 409
    assert c.post(f"/api/studies/{sid}/open", headers=AUTH).json()["status"] == "open"
    voter = TestClient(c.app)
    assert voter.post(f"/vote/{slug}/api/start", json={}).status_code == 200
    answers = []
    while (nxt := voter.get(f"/vote/{slug}/api/next").json())["item"]:
        r = voter.post(f"/vote/{slug}/api/votes", json={"item": nxt["item"], "answer": "person"})
        assert r.status_code == 200 and r.json()["stored"] is True
        answers.append(r.json()["truth"])
    res = c.get(f"/api/studies/{sid}/results", headers=AUTH).json()
    assert res["n"] == 4 and res["correct"] == answers.count("person")
    for key in ("accuracy", "ci_low", "ci_high", "p_value", "d_prime", "criterion"):
        assert key in res
    assert res["paper_accuracy"] == 0.40 and len(res["by_clip"]) == 4
    assert sum(a["n"] for a in res["by_agent"]) == 4
    assert sum(s["n"] for s in res["by_stretch"]) == 4
    rows = list(
        csv.DictReader(io.StringIO(c.get(f"/api/studies/{sid}/votes.csv", headers=AUTH).text))
    )
    assert len(rows) == 4
    assert {"voter", "clip", "truth", "answer", "time"} <= set(rows[0])
    assert {r["truth"] for r in rows} == {"synthetic", "agent"}
    assert {r["clip"] for r in rows} == {x["clip"] for x in res["by_clip"]}
    assert c.post(f"/api/studies/{sid}/pause", headers=AUTH).json()["status"] == "paused"
    nxt_item = res["by_clip"][0]["clip"]
    assert (
        voter.post(
            f"/vote/{slug}/api/votes", json={"item": nxt_item, "answer": "person"}
        ).status_code
        == 409
    )
    assert c.post(f"/api/studies/{sid}/close", headers=AUTH).json()["status"] == "closed"
    assert c.post(f"/api/studies/{sid}/open", headers=AUTH).status_code == 409
    listed = c.get("/api/studies", headers=AUTH).json()["items"]
    assert all({"id", "mode", "status", "vote_url"} <= set(s) for s in listed)


def test_every_admin_route_refuses_a_voter(served) -> None:
    c, humans, ev = served
    st = _make(c, humans, ev, n_clips=2, open_when_built=True)
    slug = st["vote_url"].rsplit("/", 1)[1]
    voter = TestClient(c.app)
    assert voter.post(f"/vote/{slug}/api/start", json={}).status_code == 200
    assert voter.cookies.get("drivelab_voter")
    # The voter's cookie is sent to every path, whatever its scope, to be sure.
    cookie = {"Cookie": f"drivelab_voter={voter.cookies.get('drivelab_voter')}"}
    public = {"/api/health", "/api/session"}
    checked = 0
    for path, ops in c.app.openapi()["paths"].items():
        if not path.startswith("/api/") or path in public or path.startswith("/api/events"):
            continue
        concrete = re.sub(r"\{action\}", "open", path)
        concrete = re.sub(r"\{[^}]+\}", "1", concrete)
        for method in ops:
            r = TestClient(c.app).request(method.upper(), concrete, headers=cookie, json={})
            assert r.status_code in (401, 403), (method, concrete, r.status_code)
            checked += 1
    assert checked > 20


def test_pair_mode_balances_sides_and_scores_the_side(served) -> None:
    c, humans, ev = served
    st = _make(c, humans, ev, mode="pair", n_clips=4, open_when_built=True)
    slug = st["vote_url"].rsplit("/", 1)[1]
    assert st["items"] == 4
    voter = TestClient(c.app)
    voter.post(f"/vote/{slug}/api/start", json={})
    while (nxt := voter.get(f"/vote/{slug}/api/next").json())["item"]:
        assert len(nxt["clips"]) == 2
        r = voter.post(f"/vote/{slug}/api/votes", json={"item": nxt["item"], "answer": "a"})
        assert r.status_code == 200
    bad = voter.post(f"/vote/{slug}/api/votes", json={"item": "x", "answer": "person"})
    assert bad.status_code == 404
    res = c.get(f"/api/studies/{st['id']}/results", headers=AUTH).json()
    sides = [x["human_side"] for x in res["by_clip"]]
    assert sorted(sides) == ["a", "a", "b", "b"]
    assert res["n"] == 4 and res["correct"] == 2 and "d_prime" not in res
    rows = list(
        csv.DictReader(io.StringIO(c.get(f"/api/studies/{st['id']}/votes.csv", headers=AUTH).text))
    )
    assert {r["truth"] for r in rows} == {"synthetic"} and {r["answer"] for r in rows} == {"a"}
