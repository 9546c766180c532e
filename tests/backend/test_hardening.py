"""The defects a fault-injecting client found (issue 16), each pinned by a test, and the
REST contract around them: one error shape, 202 answers, the missing routes."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import select

from backend.app import create_app
from backend.settings import Settings
from db import open_database
from db.models import Drive, Event, GPFit, Job, MetricPoint
from tests.backend.conftest import TOKEN
from workers.human.csvio import write_drives
from workers.human.profiles import DEFAULT_PROFILES
from workers.human.synth import record_session
from workers.jobs.import_csv import resolve

AUTH = {"Authorization": f"Bearer {TOKEN}"}
# What does not depend on the store runs on SQLite alone (the rest on PostgreSQL too).
SQLITE_ONLY = pytest.mark.parametrize("db_url", ["sqlite"], indirect=True)


@pytest.fixture(scope="module")
def csv_text() -> str:
    return write_drives(record_session(DEFAULT_PROFILES[0], rounds=1, practice_rounds=0, seed=5))


def _is_error_shape(body: dict, status: int) -> bool:
    items = body["detail"]
    return (
        isinstance(items, list)
        and len(items) >= 1
        and all({"type", "loc", "msg"} <= set(i) and isinstance(i["loc"], list) for i in items)
    ), status


def _run(client: TestClient, name: str = "r", exp: str = "e") -> dict:
    found = client.get("/api/experiments").json()["items"]
    eid = next((e["id"] for e in found if e["name"] == exp), None)
    if eid is None:
        eid = client.post("/api/experiments", json={"name": exp}).json()["id"]
    r = client.post(f"/api/experiments/{eid}/runs", json={"name": name})
    assert r.status_code == 201, r.text
    return r.json()["run"]


# -- bugs ------------------------------------------------------------------------------------


@SQLITE_ONLY
def test_import_jobs_cannot_read_files_outside_the_imports_folder(
    client: TestClient, tmp_path: Path
) -> None:
    for path in ("/etc/passwd", "../../../../etc/passwd", "a/../../x.csv", "~root/x.csv"):
        r = client.post("/api/jobs", json={"kind": "import", "params": {"path": path}})
        assert r.status_code == 422, (path, r.text)
        assert r.json()["detail"][0]["loc"][-1] == "path"
        assert "root:x:0:0" not in r.text
    assert client.get("/api/jobs").json()["total"] == 0
    # A link inside the folder that leads out is refused by the job itself.
    (tmp_path / "imports").mkdir()
    os.symlink("/etc/passwd", tmp_path / "imports" / "link.csv")
    with pytest.raises(ValueError, match="not inside the imports folder"):
        resolve("link.csv", tmp_path)
    (tmp_path / "imports" / "ok.csv").write_text("x")
    assert resolve("ok.csv", tmp_path) == (tmp_path / "imports" / "ok.csv").resolve()


@SQLITE_ONLY
def test_csv_with_carriage_return_line_ends(client: TestClient, csv_text: str) -> None:
    cr = csv_text.replace("\n", "\r")
    r = client.post("/api/drives/csv", content=cr, headers={"Content-Type": "text/csv"})
    assert r.status_code == 201, r.text
    bad = client.post("/api/drives/csv", content="a\rb", headers={"Content-Type": "text/csv"})
    assert bad.status_code == 422 and "line" in bad.json()["detail"][0]["msg"]


@SQLITE_ONLY
def test_bad_last_event_id_is_refused_before_the_stream(client: TestClient) -> None:
    for value in ("abc", "-1", "1e5", "99999999999999999999"):
        r = client.get("/api/events", headers={"Last-Event-ID": value})
        assert r.status_code == 422, value
        assert r.json()["detail"][0]["loc"] == ["header", "last-event-id"]
    # Empty: "from now", a working stream.
    with client.stream(
        "GET", "/api/events", headers={"Last-Event-ID": ""}, params={"duration_s": 0.3}
    ) as r:
        assert r.status_code == 200
        assert "event: hello" in "".join(r.iter_text())


def test_etag_is_the_same_in_every_api_process(settings: Settings) -> None:
    # Two apps on one database: what `drivelab serve --api-processes 2` runs.
    with (
        TestClient(create_app(settings), headers=AUTH) as a,
        TestClient(create_app(settings), headers=AUTH) as b,
    ):
        run = _run(a)
        with a.app.state.db.write() as s:  # type: ignore[attr-defined]
            s.add(MetricPoint(run_id=run["id"], step=10, name="loss", value=0.5))
        for path in ("/api/runs", f"/api/runs/{run['id']}/metrics"):
            tag = a.get(path).headers["etag"]
            assert b.get(path).headers["etag"] == tag
            assert b.get(path, headers={"If-None-Match": tag}).status_code == 304
            weak_list = f'"other", {tag.removeprefix("W/")}'
            assert b.get(path, headers={"If-None-Match": weak_list}).status_code == 304


@SQLITE_ONLY
def test_deleting_a_drive_a_fit_uses_is_a_conflict(client: TestClient, csv_text: str) -> None:
    drives = client.post(
        "/api/drives/csv", content=csv_text, headers={"Content-Type": "text/csv"}
    ).json()["drives"]
    with client.app.state.db.write() as s:  # type: ignore[attr-defined]
        layout_id = s.get(Drive, drives[0]["id"]).layout_id  # type: ignore[union-attr]
        fit = GPFit(
            name="f",
            layout_id=layout_id,
            source="synthetic",
            drive_ids=[drives[0]["id"]],
            track_length_m=1.0,
            d_model=b"",
            v_model=b"",
            summary={},
        )
        s.add(fit)
        s.flush()
        fit_id = fit.id
    r = client.delete(f"/api/drives/{drives[0]['id']}")
    assert r.status_code == 409 and r.json()["detail"][0]["loc"] == ["path", "drive_id"]
    assert f"[{fit_id}]" in r.json()["detail"][0]["msg"]
    assert client.get(f"/api/drives/{drives[0]['id']}").status_code == 200


@SQLITE_ONLY
def test_demos_participants_bounded_by_the_real_profiles(client: TestClient) -> None:
    n = len(DEFAULT_PROFILES)
    ok = client.post("/api/jobs", json={"kind": "demos", "params": {"participants": n}})
    assert ok.status_code == 201
    r = client.post("/api/jobs", json={"kind": "demos", "params": {"participants": n + 1}})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"][-1] == "participants"


# -- the contract ----------------------------------------------------------------------------


@SQLITE_ONLY
def test_every_error_has_one_shape(client: TestClient, anon: TestClient) -> None:
    answers = [
        anon.get("/api/runs"),  # 401
        client.get("/api/runs/424242"),  # 404
        client.get("/api/no-such-route"),  # 404 (routing)
        client.post("/api/experiments", json={"name": ""}),  # 422
        client.post("/api/drives/csv", content=b"x" * (3 * 1024 * 1024)),  # 413
        client.post("/api/drives/csv", content=b"x", headers={"Content-Type": "image/png"}),
    ]
    client.post("/api/experiments", json={"name": "dup"})
    answers.append(client.post("/api/experiments", json={"name": "dup"}))  # 409
    assert [r.status_code for r in answers] == [401, 404, 404, 422, 413, 415, 409]
    for r in answers:
        assert _is_error_shape(r.json(), r.status_code)
    assert answers[1].json()["detail"][0]["loc"] == ["path", "run_id"]
    assert answers[-1].json()["detail"][0]["loc"] == ["body", "name"]


@SQLITE_ONLY
def test_evaluation_202_is_the_evaluation_and_its_job_carries_the_run(
    client: TestClient,
) -> None:
    run = _run(client)
    r = client.post(f"/api/runs/{run['id']}/evaluations", json={"rounds": 2})
    assert r.status_code == 202, r.text
    ev = r.json()
    assert ev["status"] == "queued" and ev["run_id"] == run["id"] and ev["rounds"] == 2
    assert r.headers["location"] == f"/api/evaluations/{ev['id']}"
    assert client.get(r.headers["location"]).json()["job_id"] == ev["job_id"]
    jobs = client.get("/api/jobs", params={"run_id": run["id"]}).json()["items"]
    assert sorted(j["kind"] for j in jobs) == ["evaluate", "train"]
    listed = client.get(f"/api/runs/{run['id']}/evaluations").json()
    assert [e["id"] for e in listed["items"]] == [ev["id"]]
    assert client.get("/api/runs/424242/evaluations").status_code == 404
    # Its status follows the job's.
    assert client.post(f"/api/jobs/{ev['job_id']}/cancel").status_code == 200
    assert client.get(r.headers["location"]).json()["status"] == "cancelled"


@SQLITE_ONLY
def test_evaluation_on_another_road_without_the_human_band(client: TestClient) -> None:
    """What `drivelab reproduce` sends through the service for a generalization drive."""
    run = _run(client)
    body = {"rounds": 1, "track": "gen314", "layout": "gaussian", "layout_seed": 3,
            "random_starts": True, "human_band": False}  # fmt: skip
    r = client.post(f"/api/runs/{run['id']}/evaluations", json=body)
    assert r.status_code == 202, r.text
    job = client.get(f"/api/jobs/{r.json()['job_id']}").json()
    assert {k: job["params"][k] for k in body} == body
    bad = client.post(f"/api/runs/{run['id']}/evaluations", json={"human_band": "maybe"})
    assert bad.status_code == 422 and bad.json()["detail"][0]["loc"][-1] == "human_band"


def test_tags_note_archive_filters_and_metric_sort(client: TestClient) -> None:
    a, b, c = (_run(client, n) for n in ("a", "b", "c"))
    eid = a["experiment_id"]
    r = client.patch(f"/api/runs/{a['id']}", json={"tags": ["best", "mdn"], "note": "keeper"})
    assert r.status_code == 200 and r.json()["tags"] == ["best", "mdn"]
    client.patch(f"/api/runs/{b['id']}", json={"tags": ["mdn"]})
    assert client.patch(f"/api/runs/{b['id']}", json={"tags": ["no spaces"]}).status_code == 422

    def names(path: str = "/api/runs", **params: object) -> list[str]:
        r = client.get(path, params=params)
        assert r.status_code == 200, r.text
        return [x["name"] for x in r.json()["items"]]

    assert names(tag="mdn", sort="name") == ["a", "b"]
    assert names(tag=["mdn", "best"]) == ["a"]
    assert names(status="queued", sort="name") == ["a", "b", "c"]
    assert names(config="policy=mdn", sort="name") == ["a", "b", "c"]
    assert names(config="total_steps=20000", sort="name") == ["a", "b", "c"]
    assert names(config="total_steps=1") == []
    bad = client.get("/api/runs", params={"config": "no equals"})
    assert bad.status_code == 422 and bad.json()["detail"][0]["loc"] == ["query", "config"]
    # Sorted by the final value of a metric (runs without it last).
    with client.app.state.db.write() as s:  # type: ignore[attr-defined]
        for run, first, final in ((a, 9.0, 1.0), (b, 0.0, 5.0)):
            s.add(MetricPoint(run_id=run["id"], step=1, name="charts/return", value=first))
            s.add(MetricPoint(run_id=run["id"], step=2, name="charts/return", value=final))
    assert names(sort="-metric:charts/return") == ["b", "a", "c"]
    assert names(sort="metric:charts/return") == ["a", "b", "c"]
    # Archived runs leave the lists unless asked for.
    client.patch(f"/api/runs/{c['id']}", json={"archived": True})
    assert names(f"/api/experiments/{eid}/runs", sort="name") == ["a", "b"]
    assert names(archived="only") == ["c"]
    assert len(names(archived="include")) == 3
    assert client.get("/api/experiments/424242/runs").status_code == 404
    # A run event says which run and what changed.
    with client.app.state.db.read() as s:  # type: ignore[attr-defined]
        data = s.scalars(
            select(Event.data).where(Event.topic == "run", Event.run_id == a["id"])
        ).all()
    assert {"run_id": a["id"], "changed": ["note", "tags"], "note": "keeper"}.items() <= data[
        -1
    ].items()


def test_deleting_runs_and_experiments_removes_their_artifacts(client: TestClient) -> None:
    run = _run(client, "doomed", exp="gone")
    db = client.app.state.db  # type: ignore[attr-defined]
    folder = db.artifact_dir / "runs" / str(run["id"])
    (folder / "checkpoints").mkdir(parents=True)
    (folder / "checkpoints" / "last.pt").write_bytes(b"x")
    with db.write() as s:
        s.add(MetricPoint(run_id=run["id"], step=1, name="loss", value=1.0))
        s.get(Job, run["job_id"]).status = "running"  # type: ignore[union-attr]
    conflict = client.delete(f"/api/runs/{run['id']}")
    assert conflict.status_code == 409 and folder.is_dir()
    with db.write() as s:
        s.get(Job, run["job_id"]).status = "queued"  # type: ignore[union-attr]
    assert client.delete(f"/api/runs/{run['id']}").status_code == 204
    assert client.get(f"/api/runs/{run['id']}").status_code == 404
    assert not folder.exists()
    assert client.get(f"/api/jobs/{run['job_id']}").json()["status"] == "cancelled"
    other = _run(client, "also", exp="gone")
    assert client.delete(f"/api/experiments/{other['experiment_id']}").status_code == 204
    assert client.get(f"/api/runs/{other['id']}").status_code == 404
    assert client.get(f"/api/experiments/{other['experiment_id']}").status_code == 404


@SQLITE_ONLY
def test_multipart_upload_and_the_same_file_stored_once(client: TestClient, csv_text: str) -> None:
    files = {"file": ("drive.csv", csv_text.encode(), "text/csv")}
    first = client.post("/api/drives/csv", files=files)
    assert first.status_code == 201, first.text
    again = client.post("/api/drives/csv", content=csv_text, headers={"Content-Type": "text/csv"})
    assert again.status_code == 200 and again.json()["duplicate"] is True
    assert [d["id"] for d in again.json()["drives"]] == [d["id"] for d in first.json()["drives"]]
    assert client.get("/api/drives").json()["total"] == len(first.json()["drives"])
    empty_form = client.post("/api/drives/csv", files={"other": ("x", b"1")})
    assert empty_form.status_code == 422 and empty_form.json()["detail"][0]["loc"] == [
        "body",
        "file",
    ]


@SQLITE_ONLY
def test_openapi_lists_every_status_with_the_error_body(client: TestClient) -> None:
    spec = client.get("/openapi.json").json()
    assert "HTTPValidationError" not in spec["components"]["schemas"]
    for path, item in spec["paths"].items():
        for method, op in item.items():
            codes = set(op["responses"])
            if path.startswith("/api/") and path not in ("/api/health", "/api/session"):
                assert "401" in codes, (method, path)
            if "{" in path:
                assert "404" in codes, (method, path)
            if op.get("parameters") or op.get("requestBody"):
                ref = op["responses"]["422"]["content"]["application/json"]["schema"]["$ref"]
                assert ref.endswith("/ErrorBody"), (method, path)
    job_in = spec["paths"]["/api/jobs"]["post"]["requestBody"]["content"]["application/json"]
    assert "discriminator" in str(job_in) or "oneOf" in str(spec["components"]["schemas"])
    place = spec["components"]["schemas"]["DemosParams"]["properties"]
    assert "paper" in str(place["track"]) and "enum" in str(place["track"])
    assert "enum" in str(place["layout"])


@SQLITE_ONLY
def test_job_logs_keep_every_attempt(client: TestClient) -> None:
    from db import queue

    job_id = client.post("/api/jobs", json={"kind": "demos", "params": {}}).json()["id"]
    db = open_database(client.app.state.settings.db_url, migrate=False)  # type: ignore[attr-defined]
    try:
        for n in (1, 2):
            assert queue.claim(db, "w", kinds=["demos"]) is not None
            queue.heartbeat(db, job_id, "w", log_tail=f"try {n}")
            if n == 1:
                queue.release_workers(db, ["w"], "killed", crashed=True)
            else:
                queue.finish(db, job_id, "w", "failed", error="boom", log_tail="try 2 failed")
    finally:
        db.dispose()
    logs = client.get(f"/api/jobs/{job_id}/logs").json()
    assert [(a["attempt"], a["outcome"], a["text"]) for a in logs["attempts"]] == [
        (1, "lost", "try 1"),
        (2, "failed", "try 2 failed"),
    ]
