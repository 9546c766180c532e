"""The public voting side: blindness (a scripted voter that sees every byte but the motion
stays at chance), one vote per voter per clip, rate limits, and no way into the admin side."""

from __future__ import annotations

import csv
import hashlib
import io
import json
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from scipy import stats as sps

from backend.app import create_app
from backend.settings import Settings
from backend.studies.limits import Limiter, VoteLimits
from tests.backend.study_data import make_sources
from tests.db import fixtures

TOKEN = "vote-token-0123456789abcdef"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
# Four studies of 100 clips, one voter each: 400 votes on 400 distinct clips (a rule that reads
# a clip's bytes must be judged over independent clips, not over repeats of a few).
N_ITEMS = 100
N_STUDIES = 4


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[TestClient, list[int], int]]:
    home: Path = tmp_path_factory.mktemp("vote")
    app = create_app(Settings(db_url=f"sqlite:///{home / 'drivelab.db'}", admin_token=TOKEN))
    humans, ev = make_sources(app.state.db)
    with TestClient(app) as c:
        yield c, humans, ev


def _study(c: TestClient, humans: list[int], ev: int, **kw: object) -> tuple[int, str]:
    body = {"name": "v", "human_drive_ids": humans, "evaluation_ids": [ev], "open_when_built": True}
    r = c.post("/api/studies", json=body | kw, headers=AUTH)
    assert r.status_code == 201, r.text
    return r.json()["id"], r.json()["vote_url"].rsplit("/", 1)[1]


def _bit(text: str) -> bool:
    return hashlib.sha256(text.encode()).digest()[0] & 1 == 1


def test_a_voter_who_sees_everything_but_the_motion_stays_at_chance(served) -> None:
    c, humans, ev = served
    c.app.state.vote_limits = VoteLimits(Limiter(0), Limiter(0), Limiter(0))
    observed: list[dict[str, object]] = []
    truth_of: dict[str, str] = {}
    pages = set()
    for _ in range(N_STUDIES):
        sid, slug = _study(c, humans, ev, n_clips=N_ITEMS)
        # The module's client, whose portal stays open (a new TestClient per request costs a
        # thread and an event loop); a fresh cookie jar makes it a new voter.
        voter = c
        voter.cookies.clear()
        pages.add(voter.get(f"/vote/{slug}").content)
        voter.post(f"/vote/{slug}/api/start", json={})
        position = 0
        while True:
            t0 = time.perf_counter()
            nxt = voter.get(f"/vote/{slug}/api/next")
            next_s = time.perf_counter() - t0
            item = nxt.json()["item"]
            if item is None:
                break
            clip_id = nxt.json()["clips"][0]
            t0 = time.perf_counter()
            r = voter.get(f"/vote/{slug}/api/clips/{clip_id}")
            clip_s = time.perf_counter() - t0
            body = json.loads(r.content)
            # Everything but the motion: ids, sizes, headers, timings, order, keys, the road.
            observed.append(
                {
                    "item": item,
                    "clip": clip_id,
                    "size": len(r.content),
                    "headers": tuple(sorted((k, x) for k, x in r.headers.items() if k != "etag")),
                    "etag": r.headers["etag"],
                    "keys": tuple(body),
                    "geometry": json.dumps(body["geometry"]),
                    "pad": len(body["pad"]),
                    "next_s": next_s,
                    "clip_s": clip_s,
                    "position": position,
                }
            )
            answer = "person" if _bit(item) else "computer"
            a = voter.post(f"/vote/{slug}/api/votes", json={"item": item, "answer": answer})
            assert a.status_code == 200 and set(a.json()) == {"item", "stored", "done", "total"}
            position += 1
        csv_text = c.get(f"/api/studies/{sid}/votes.csv", headers=AUTH).text
        truth_of |= {r["clip"]: r["truth"] for r in csv.DictReader(io.StringIO(csv_text))}
    assert len(pages) == 1  # the same HTML for every study and voter
    assert len(observed) >= 400
    # What is plainly the same for every clip: size, headers, keys.
    assert len({o["size"] for o in observed}) == 1
    assert len({o["headers"] for o in observed}) == 1
    assert len({o["keys"] for o in observed}) == 1
    human = [truth_of[o["item"]] != "agent" for o in observed]
    assert len(truth_of) == len(observed)
    med = {k: sorted(o[k] for o in observed)[len(observed) // 2] for k in ("next_s", "clip_s")}
    rules = {
        "item id bit": [_bit(o["item"]) for o in observed],
        "clip id bit": [_bit(o["clip"]) for o in observed],
        "item id sorts low": [o["item"] < o["clip"] for o in observed],
        "etag bit": [int(o["etag"].strip('"')[0], 16) < 8 for o in observed],
        "size": [o["size"] > observed[0]["size"] for o in observed],
        "pad longer than median": [
            o["pad"] > sorted(x["pad"] for x in observed)[len(observed) // 2] for o in observed
        ],
        "slow next": [o["next_s"] > med["next_s"] for o in observed],
        "slow clip": [o["clip_s"] > med["clip_s"] for o in observed],
        "early in the order": [o["position"] < N_ITEMS // 2 for o in observed],
        "even position": [o["position"] % 2 == 0 for o in observed],
        "road bit": [_bit(o["geometry"]) for o in observed],
        "headers as the first": [o["headers"] == observed[0]["headers"] for o in observed],
    }
    p_values = {}
    for name, says_human in rules.items():
        hits = sum(a == b for a, b in zip(says_human, human, strict=True))
        p_values[name] = sps.binomtest(hits, len(human), 0.5).pvalue
    # The best of the rules, corrected for trying them all (Bonferroni), is at chance.
    best = min(p_values, key=p_values.get)
    assert p_values[best] * len(rules) > 0.01, (best, p_values)


def test_ballot_stuffing_counts_once(served) -> None:
    c, humans, ev = served
    c.app.state.vote_limits = VoteLimits(Limiter(0), Limiter(0), Limiter(0))
    sid, slug = _study(c, humans, ev, n_clips=4)
    voter = TestClient(c.app)
    voter.post(f"/vote/{slug}/api/start", json={})
    item = voter.get(f"/vote/{slug}/api/next").json()["item"]
    stored = [
        voter.post(
            f"/vote/{slug}/api/votes", json={"item": item, "answer": ("person", "computer")[k % 2]}
        ).json()["stored"]
        for k in range(30)
    ]
    assert stored == [True] + [False] * 29
    res = c.get(f"/api/studies/{sid}/results", headers=AUTH).json()
    assert res["n"] == 1 and res["voters"] == 1
    # A vote without a voter cookie is refused; the next item moves on.
    assert (
        TestClient(c.app)
        .post(f"/vote/{slug}/api/votes", json={"item": item, "answer": "person"})
        .status_code
        == 403
    )
    assert voter.get(f"/vote/{slug}/api/next").json()["item"] != item


def test_rate_limits_per_voter_and_per_address(served) -> None:
    c, humans, ev = served
    c.app.state.vote_limits = VoteLimits(Limiter(6), Limiter(0), Limiter(3))
    _sid, slug = _study(c, humans, ev, n_clips=20)
    voter = TestClient(c.app)
    voter.post(f"/vote/{slug}/api/start", json={})
    codes = []
    for _ in range(8):
        item = voter.get(f"/vote/{slug}/api/next").json()["item"]
        r = voter.post(f"/vote/{slug}/api/votes", json={"item": item, "answer": "person"})
        codes.append(r.status_code)
    assert codes[:5] == [200] * 5 and 429 in codes[5:]
    r429 = voter.post(f"/vote/{slug}/api/votes", json={"item": item, "answer": "person"})
    assert r429.status_code == 429 and int(r429.headers["retry-after"]) >= 1
    assert r429.json()["detail"][0]["type"] == "rate_limited"
    # New voters from one address: the bucket holds 5.
    new = [TestClient(c.app).post(f"/vote/{slug}/api/start", json={}).status_code for _ in range(7)]
    assert new.count(200) == 4 and new[-1] == 429  # the first voter took one token


def test_voting_side_shares_no_cookie_and_errors_alike(served) -> None:
    c, humans, ev = served
    c.app.state.vote_limits = VoteLimits(Limiter(0), Limiter(0), Limiter(0))
    _sid, slug = _study(c, humans, ev, n_clips=2, consent="I agree to take part.")
    voter = TestClient(c.app)
    r = voter.post(f"/vote/{slug}/api/start", json={})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "consent"]
    r = voter.post(f"/vote/{slug}/api/start", json={"consent": True})
    cookie = r.headers["set-cookie"]
    assert "drivelab_voter=" in cookie and f"Path=/vote/{slug}" in cookie and "HttpOnly" in cookie
    assert "drivelab_session" not in cookie
    a = voter.get(f"/vote/{slug}/api/clips/nosuchclip")
    b = voter.post(f"/vote/{slug}/api/votes", json={"item": "nosuchclip", "answer": "person"})
    assert a.status_code == b.status_code == 404
    assert a.headers["cache-control"] == "no-store"
    # The voting page asks nothing of the admin API.
    js = (Path(__file__).resolve().parents[2] / "web/js/vote.js").read_text()
    assert "const base = `/vote/${encodeURIComponent(slug)}/api`;" in js
    assert '"/api' not in js and "`/api" not in js and "'/api" not in js
    assert "lib/api.js" not in js and "shell.js" not in js


any_db_url = fixtures.any_db_url


def test_voting_works_on_every_store(any_db_url: str) -> None:
    app = create_app(Settings(db_url=any_db_url, admin_token=TOKEN))
    app.state.vote_limits = VoteLimits(Limiter(0), Limiter(0), Limiter(0))
    humans, ev = make_sources(app.state.db, humans=2, agent_rounds=2, seconds=60.0)
    with TestClient(app) as c:
        sid, slug = _study(c, humans, ev, n_clips=4, show_labels=True)
        voter = TestClient(app)
        assert voter.post(f"/vote/{slug}/api/start", json={}).status_code == 200
        item = voter.get(f"/vote/{slug}/api/next").json()["item"]
        first = voter.post(f"/vote/{slug}/api/votes", json={"item": item, "answer": "person"})
        again = voter.post(f"/vote/{slug}/api/votes", json={"item": item, "answer": "computer"})
        assert first.json()["stored"] and not again.json()["stored"]
        assert again.json()["your_answer"] == "person" and first.json()["done"] == 1
        assert c.get(f"/api/studies/{sid}/results", headers=AUTH).json()["n"] == 1
        c.post(f"/api/studies/{sid}/pause", headers=AUTH)
        nxt = voter.get(f"/vote/{slug}/api/next").json()["item"]
        late = voter.post(f"/vote/{slug}/api/votes", json={"item": nxt, "answer": "person"})
        assert late.status_code == 409
