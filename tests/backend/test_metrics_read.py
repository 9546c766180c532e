"""A cached metric answer, extended as points arrive, equals the answer read afresh."""

from __future__ import annotations

import json
import math
import random

import pytest
from fastapi.testclient import TestClient

from backend import metrics_read
from db import Database, metrics
from db.models import MetricPoint, Run
from tests.db.fixtures import make_run


def _fresh(db: Database, key: metrics_read.Key) -> dict:
    return json.loads(metrics_read.build(db, key).body)


def _counting_full(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    calls: list[int] = []
    full = metrics_read._full

    def counted(*a, **kw):
        calls.append(1)
        return full(*a, **kw)

    monkeypatch.setattr(metrics_read, "_full", counted)
    return calls


def test_appended_updates_extend_the_answer_exactly(
    db: Database, monkeypatch: pytest.MonkeyPatch
) -> None:
    run_id = make_run(db, status="running")
    rng = random.Random(0)
    names = [f"losses/{i}" for i in range(6)]
    key = (run_id, -1, (), 100_000)
    entry = metrics_read.build(db, key)
    full_builds = _counting_full(monkeypatch)
    step = 0
    for _ in range(40):
        step += rng.choice([1, 512])
        values = {n: rng.gauss(0, 1) for n in rng.sample(names, rng.randint(1, 6))}
        if rng.random() < 0.1:
            values[names[0]] = rng.choice([math.nan, math.inf, -math.inf])  # NaN: not stored
        with db.write() as s:
            metrics.record(s, run_id, step, values)
            if rng.random() < 0.3:
                # A second write at the same step (evaluation metrics after the update).
                metrics.record(s, run_id, step, {"eval/late": 1.5})
        entry = metrics_read.build(db, key, entry)
        assert json.loads(entry.body) == _fresh(db, key)
    # Besides the 40 fresh reads of the comparison, only the first answer with points (the
    # old one was empty) was read whole: every later append extended it.
    assert len(full_builds) == 41
    body = json.loads(entry.body)
    assert None in body["series"][names[0]]["value"]  # infinities became null


def test_anything_but_a_pure_append_reads_afresh(
    db: Database, monkeypatch: pytest.MonkeyPatch
) -> None:
    run_id = make_run(db, status="running")
    key = (run_id, -1, (), 100_000)
    with db.write() as s:
        for step in (100, 200, 300):
            metrics.record(s, run_id, step, {"a": step / 100, "b": -step})
    entry = metrics_read.build(db, key)
    full_builds = _counting_full(monkeypatch)
    # A point inserted before the last step (not the way a worker writes, but possible).
    with db.write() as s:
        s.add(MetricPoint(run_id=run_id, step=150, name="a", value=9.0))
    entry = metrics_read.build(db, key, entry)
    assert len(full_builds) == 1
    assert json.loads(entry.body)["series"]["a"]["step"] == [100, 150, 200, 300]
    # A changed value.
    with db.write() as s:
        s.query(MetricPoint).filter_by(step=300, name="b").update({"value": 1.0})
    entry = metrics_read.build(db, key, entry)
    assert len(full_builds) == 2 and json.loads(entry.body)["series"]["b"]["value"][-1] == 1.0
    # A limit that the appended points would pass: the answer stays the first `limit`.
    small = (run_id, -1, (), 9)
    entry = metrics_read.build(db, small)
    with db.write() as s:
        metrics.record(s, run_id, 400, {"a": 4.0, "b": -400.0})
    entry = metrics_read.build(db, small, entry)
    assert json.loads(entry.body) == _fresh(db, small)
    assert sum(len(v["step"]) for v in json.loads(entry.body)["series"].values()) == 9
    # A names filter: its revision also counts other names, so it is read afresh.
    only_a = (run_id, 150, ("a",), 100)
    entry = metrics_read.build(db, only_a)
    n = len(full_builds)
    with db.write() as s:
        metrics.record(s, run_id, 500, {"a": 5.0, "b": -5.0})
    entry = metrics_read.build(db, only_a, entry)
    assert len(full_builds) == n + 1
    assert json.loads(entry.body)["series"] == {"a": {"step": [200, 300, 400, 500],
                                                       "value": [2.0, 3.0, 4.0, 5.0]}}  # fmt: skip


def test_the_api_never_serves_a_stale_answer(client: TestClient, db: Database) -> None:
    eid = client.post("/api/experiments", json={"name": "e"}).json()["id"]
    run_id = client.post(f"/api/experiments/{eid}/runs", json={"name": "r"}).json()["run"]["id"]
    url = f"/api/runs/{run_id}/metrics"
    etags = set()
    for step in range(1, 6):
        with db.write() as s:
            metrics.record(s, run_id, step * 10, {"loss": 1.0 / step})
        r = client.get(url)
        assert r.json()["series"]["loss"]["step"] == [10 * i for i in range(1, step + 1)]
        etags.add(r.headers["etag"])
        # The same answer again: 304 to a client that holds it.
        again = client.get(url, headers={"If-None-Match": r.headers["etag"]})
        assert again.status_code == 304 and again.content == b""
    assert len(etags) == 5

    listed = client.get("/api/runs")
    assert listed.json()["items"][0]["last_step"] == 50
    tag = listed.headers["etag"]
    assert client.get("/api/runs", headers={"If-None-Match": tag}).status_code == 304
    with db.write() as s:
        s.get(Run, run_id).status = "succeeded"
    fresh = client.get("/api/runs", headers={"If-None-Match": tag})
    assert fresh.status_code == 200 and fresh.json()["items"][0]["status"] == "succeeded"
    assert fresh.headers["etag"] != tag
    # Another page of the same data is its own entry.
    assert client.get("/api/runs", params={"status": "queued"}).json()["total"] == 0
