from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from backend.app import create_app
from backend.settings import Settings
from db import open_database, queue
from db.models import MetricPoint


def test_health_needs_no_token_and_the_rest_does(anon: TestClient) -> None:
    r = anon.get("/api/health")
    assert r.status_code == 200 and r.json()["status"] == "ok"
    assert r.json()["schema_revision"] is not None
    for path in ("/api/runs", "/api/jobs", "/api/tracks", "/api/events"):
        assert anon.get(path).status_code == 401, path
    assert anon.post("/api/experiments", json={"name": "x"}).status_code == 401
    bad = anon.get("/api/runs", headers={"Authorization": "Bearer wrong-token-xxxxxxxx"})
    assert bad.status_code == 401


def test_token_is_made_once_in_the_data_folder(
    db_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    app = create_app(Settings(db_url=db_url))
    assert app.state.token_created
    token_file = Path(app.state.db.data_dir) / "admin_token"
    assert stat.S_IMODE(os.stat(token_file).st_mode) == 0o600
    again = create_app(Settings(db_url=db_url))
    assert not again.state.token_created
    assert again.state.admin_token == app.state.admin_token
    monkeypatch.setenv("DRIVELAB_ADMIN_TOKEN", "from-the-environment-123")
    assert create_app(Settings(db_url=db_url)).state.admin_token == "from-the-environment-123"


def test_cors_closed_unless_configured(settings: Settings) -> None:
    pre = {"Origin": "http://evil.example", "Access-Control-Request-Method": "GET"}
    with TestClient(create_app(settings)) as c:
        r = c.options("/api/runs", headers=pre)
        assert "access-control-allow-origin" not in r.headers
    settings.cors_origins = ["http://ok.example"]
    with TestClient(create_app(settings)) as c:
        r = c.options("/api/runs", headers={**pre, "Origin": "http://ok.example"})
        assert r.headers["access-control-allow-origin"] == "http://ok.example"


def test_tracks_and_geometry(client: TestClient) -> None:
    tracks = client.get("/api/tracks").json()
    assert {"paper"} <= {t["name"] for t in tracks}
    assert client.get("/api/tracks/nope").status_code == 404
    g = client.get("/api/tracks/paper/geometry", params={"layout": "paper17"})
    assert g.status_code == 200 and g.json()["units"] == "m"
    bad = client.get("/api/tracks/paper/geometry", params={"layout": "nope"})
    assert bad.status_code == 422 and bad.json()["detail"][0]["loc"] == ["query", "layout"]


def test_experiment_run_job_lifecycle(client: TestClient) -> None:
    exp = client.post("/api/experiments", json={"name": "e1"})
    assert exp.status_code == 201
    eid = exp.json()["id"]
    assert client.post("/api/experiments", json={"name": "e1"}).status_code == 409
    r = client.post(
        f"/api/experiments/{eid}/runs", json={"name": "r1", "config": {"total_steps": 500}}
    )
    assert r.status_code == 201, r.text
    run, job = r.json()["run"], r.json()["job"]
    assert (
        run["status"] == "queued"
        and job["kind"] == "train"
        and job["params"] == {"run_id": run["id"]}
    )
    assert run["config"]["total_steps"] == 500
    assert client.post(f"/api/experiments/{eid}/runs", json={"name": "r1"}).status_code == 409
    assert client.post("/api/experiments/999/runs", json={"name": "r"}).status_code == 404
    # Cancelling the queued training cancels the run; cancelling again conflicts.
    c = client.post(f"/api/jobs/{job['id']}/cancel")
    assert c.status_code == 200 and c.json()["status"] == "cancelled"
    assert client.get(f"/api/runs/{run['id']}").json()["status"] == "cancelled"
    assert client.post(f"/api/jobs/{job['id']}/cancel").status_code == 409
    rt = client.post(f"/api/jobs/{job['id']}/retry")
    assert rt.status_code == 200 and rt.json()["status"] == "queued"
    assert client.post(f"/api/jobs/{job['id']}/retry").status_code == 409
    assert client.get("/api/jobs/424242").status_code == 404
    logs = client.get(f"/api/jobs/{job['id']}/logs")
    assert logs.status_code == 200 and logs.json()["status"] == "queued"


def test_422_names_the_field(client: TestClient) -> None:
    eid = client.post("/api/experiments", json={"name": "e"}).json()["id"]
    r = client.post(
        f"/api/experiments/{eid}/runs", json={"name": "r", "config": {"track": "atlantis"}}
    )
    assert r.status_code == 422
    assert r.json()["detail"][0]["loc"] == ["body", "config", "track"]
    assert "atlantis" in r.json()["detail"][0]["msg"]
    r = client.post("/api/jobs", json={"kind": "demos", "params": {"participants": 0}})
    # The job kind names its parameter schema (a discriminated union).
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == [
        "body",
        "demos",
        "params",
        "participants",
    ]
    r = client.post("/api/jobs", json={"kind": "nope"})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "kind"]
    # Nothing was written by the failed requests.
    assert client.get("/api/runs").json()["total"] == 0
    assert client.get("/api/jobs").json()["total"] == 0


def test_training_options_are_checked_when_the_run_is_made(client: TestClient) -> None:
    eid = client.post("/api/experiments", json={"name": "e"}).json()["id"]
    url = f"/api/experiments/{eid}/runs"
    for overrides, says in [
        ({"learning_rate": "fast"}, "learning_rate: Input should be a valid number"),
        ({"hidden_sizes": [64, "x"]}, "hidden_sizes.1"),
        ({"batch_size": 500}, "batch_size must be a multiple of minibatch_size"),
        ({"reward": {"weights": {"fun": 1.0}}}, "unknown reward terms ['fun']"),
        ({"warp_speed": 9}, "unknown training options ['warp_speed']"),
        ({"num_envs": 8}, "set ['num_envs'] as fields"),
        ({"torque_lag_s": -0.3}, "torque_lag_s must be within 0-5 s"),
        ({"path_spread_ramp_minutes": 0}, "path_spread_ramp_minutes must be more than 0"),
        ({"reward": {"path_spread": 2}}, "reward.path_spread must be within 0-1"),
    ]:
        r = client.post(url, json={"name": "r", "config": {"overrides": overrides}})
        assert r.status_code == 422, overrides
        detail = r.json()["detail"][0]
        assert detail["loc"] == ["body", "config", "overrides"] and says in detail["msg"]
    assert client.get("/api/runs").json()["total"] == 0
    assert client.get("/api/jobs").json()["total"] == 0
    # Good options are stored as the learner reads them.
    ok = {"learning_rate": "1e-4", "hidden_sizes": [64, 64], "reward": {"mode": "deterministic"}}
    r = client.post(url, json={"name": "r", "config": {"overrides": ok}})
    assert r.status_code == 201
    stored = r.json()["run"]["config"]["overrides"]
    assert stored["learning_rate"] == 1e-4 and stored["hidden_sizes"] == [64, 64]
    assert (
        stored["reward"]["mode"] == "deterministic" and "speed_match" in stored["reward"]["weights"]
    )


def test_the_run_form_offers_list_options_as_lists(client: TestClient) -> None:
    """A list option (a layout pool) is typed `list` in the form, so the page sends a list."""
    options = {f["name"]: f for f in client.get("/api/forms").json()["run"]["overrides"]}
    assert options["layout_pool"]["type"] == "list" and options["layout_pool"]["nullable"]
    assert options["learning_rate"]["type"] == "number"
    eid = client.post("/api/experiments", json={"name": "pool"}).json()["id"]
    body = {"name": "r", "config": {"overrides": {"layout_pool": ["paper17", "gaussian"]}}}
    r = client.post(f"/api/experiments/{eid}/runs", json=body)
    assert r.status_code == 201, r.text
    assert r.json()["run"]["config"]["overrides"]["layout_pool"] == ["paper17", "gaussian"]


def test_runs_filter_sort_paginate(client: TestClient) -> None:
    eid = client.post("/api/experiments", json={"name": "e"}).json()["id"]
    for name in ("b", "a", "c"):
        client.post(f"/api/experiments/{eid}/runs", json={"name": name})
    page = client.get("/api/runs", params={"sort": "name", "limit": 2}).json()
    assert [r["name"] for r in page["items"]] == ["a", "b"] and page["total"] == 3
    page = client.get("/api/runs", params={"sort": "name", "limit": 2, "offset": 2}).json()
    assert [r["name"] for r in page["items"]] == ["c"]
    assert client.get("/api/runs", params={"name": "a"}).json()["total"] == 1
    assert client.get("/api/runs", params={"status": "running"}).json()["total"] == 0
    assert client.get("/api/runs", params={"sort": "bogus"}).status_code == 422


def test_metrics_since_step(client: TestClient, settings: Settings) -> None:
    eid = client.post("/api/experiments", json={"name": "e"}).json()["id"]
    run_id = client.post(f"/api/experiments/{eid}/runs", json={"name": "r"}).json()["run"]["id"]
    db = open_database(settings.db_url, migrate=False)
    with db.write() as s:
        for step in range(1, 11):
            s.add(MetricPoint(run_id=run_id, step=step * 100, name="loss", value=1.0 / step))
            s.add(MetricPoint(run_id=run_id, step=step * 100, name="sps", value=50.0))
    db.dispose()
    m = client.get(f"/api/runs/{run_id}/metrics").json()
    assert m["series"]["loss"]["step"] == [100 * i for i in range(1, 11)]
    assert m["last_step"] == 1000
    m = client.get(
        f"/api/runs/{run_id}/metrics", params={"since_step": 800, "names": "loss"}
    ).json()
    assert list(m["series"]) == ["loss"] and m["series"]["loss"]["step"] == [900, 1000]
    assert client.get("/api/runs/999/metrics").status_code == 404


def test_upload_is_size_limited(client: TestClient, settings: Settings) -> None:
    too_big = b"x" * (settings.max_body_bytes + 1)
    r = client.post("/api/drives/csv", content=too_big, headers={"Content-Type": "text/csv"})
    assert r.status_code == 413
    assert client.get("/api/drives").json()["total"] == 0


def test_job_queue_via_api(client: TestClient, settings: Settings) -> None:
    r = client.post("/api/jobs", json={"kind": "demos", "params": {"participants": 2, "rounds": 2}})
    assert r.status_code == 201, r.text
    job = r.json()
    assert job["params"]["participants"] == 2 and job["params"]["track"] == "paper"
    dep = client.post("/api/jobs", json={"kind": "gp-fit", "after_job_id": job["id"]})
    assert dep.status_code == 201 and dep.json()["after_job_id"] == job["id"]
    assert (
        client.post("/api/jobs", json={"kind": "gp-fit", "after_job_id": 9999}).status_code == 404
    )
    db = open_database(settings.db_url, migrate=False)
    claimed = queue.claim(db, "w")
    assert claimed is not None and claimed.id == job["id"]
    db.dispose()
    listed = client.get("/api/jobs", params={"status": "running"}).json()
    assert [j["id"] for j in listed["items"]] == [job["id"]]
    c = client.post(f"/api/jobs/{job['id']}/cancel").json()
    assert c["status"] == "running" and c["cancel_requested"]


def test_openapi_docs_and_static_pages(anon: TestClient) -> None:
    assert anon.get("/docs").status_code == 200
    spec = anon.get("/openapi.json").json()
    assert "/api/runs/{run_id}/metrics" in spec["paths"]
    from backend.app import WEB_DIR

    # Without a session, `/` is the sign-in page: a password input for the admin token.
    page = anon.get("/")
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    assert 'type="password"' in page.text
    figures = sorted((WEB_DIR / "figures").glob("*.png"))
    if figures:  # the web folder is served as it is, without a token
        r = anon.get(f"/figures/{figures[0].name}")
        assert r.status_code == 200 and r.headers["content-type"] == "image/png"
