"""Drives (CSV upload and download, samples) and GP fits (bands, samples) with real data."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from fastapi.testclient import TestClient

from backend.settings import Settings
from db import open_database
from workers.human.csvio import parse_drives, write_drives
from workers.human.profiles import DEFAULT_PROFILES
from workers.human.synth import record_session
from workers.runner.local import WorkerSettings, worker_loop


@pytest.fixture(scope="module")
def csv_text() -> str:
    drives = record_session(DEFAULT_PROFILES[0], rounds=2, practice_rounds=0, seed=3)
    return write_drives(drives)


def test_csv_upload_download_and_samples(client: TestClient, csv_text: str) -> None:
    r = client.post("/api/drives/csv", content=csv_text, headers={"Content-Type": "text/csv"})
    assert r.status_code == 201, r.text
    drives = r.json()["drives"]
    assert [d["round"] for d in drives] == [1, 2] and drives[0]["source"] == "synthetic"
    listed = client.get("/api/drives", params={"driver": drives[0]["driver"], "round": 2})
    assert [d["id"] for d in listed.json()["items"]] == [drives[1]["id"]]
    samples = client.get(f"/api/drives/{drives[0]['id']}/samples", params={"every": 10}).json()
    original = parse_drives(csv_text)[0]
    np.testing.assert_allclose(samples["columns"]["s_m"], original["s_m"][::10])
    csv = client.get(f"/api/drives/{drives[0]['id']}/csv")
    assert csv.status_code == 200 and csv.headers["content-type"].startswith("text/csv")
    back = parse_drives(csv.text)[0]
    np.testing.assert_allclose(back["V_kmh"], original["V_kmh"])
    assert client.get("/api/drives/99999/samples").status_code == 404
    assert client.delete(f"/api/drives/{drives[1]['id']}").status_code == 204
    assert client.get(f"/api/drives/{drives[1]['id']}").status_code == 404


def test_bad_csv_is_422_and_stores_nothing(client: TestClient, csv_text: str) -> None:
    broken = csv_text.replace("paper17", "nowhere", 1)
    r = client.post("/api/drives/csv", content=broken, headers={"Content-Type": "text/csv"})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"][0] == "body"
    r = client.post("/api/drives/csv", content=b"\xff\xfe", headers={"Content-Type": "text/csv"})
    assert r.status_code == 422
    assert client.get("/api/drives").json()["total"] == 0


@pytest.mark.sqlite_only
def test_gp_fit_job_then_bands_and_samples(
    client: TestClient, settings: Settings, csv_text: str
) -> None:
    drives = client.post(
        "/api/drives/csv", content=csv_text, headers={"Content-Type": "text/csv"}
    ).json()["drives"]
    bad = client.post("/api/gp-fits", json={"driver": "x", "track": "nowhere"})
    assert bad.status_code == 422 and bad.json()["detail"][0]["loc"] == ["body", "track"]
    # 202: the fit itself (queued), its job, and where to find it.
    queued = client.post("/api/gp-fits", json={"driver": drives[0]["driver"]})
    assert queued.status_code == 202, queued.text
    fit_id, job_id = queued.json()["id"], queued.json()["job_id"]
    assert queued.headers["location"] == f"/api/gp-fits/{fit_id}"
    assert client.get(f"/api/gp-fits/{fit_id}").json()["status"] == "queued"
    early = client.get(f"/api/gp-fits/{fit_id}/bands")
    assert early.status_code == 409 and early.json()["detail"][0]["type"] == "conflict"
    db = open_database(settings.db_url, migrate=False)
    worker_loop(db, "w", threading.Event(), WorkerSettings(exit_when_idle=True, poll_s=0.05))
    db.dispose()
    done = client.get(f"/api/jobs/{job_id}").json()
    assert done["status"] == "succeeded", done["error"]
    assert done["result"]["gp_fit_id"] == fit_id
    assert done["progress"] == 1.0 and done["message"] == "done"
    fit = client.get(queued.headers["location"]).json()
    assert fit["status"] == "succeeded" and fit["track_length_m"] > 0
    assert sorted(fit["drive_ids"]) == sorted(d["id"] for d in drives)
    # A drive the fit is made from cannot go while the fit is there.
    gone = client.delete(f"/api/drives/{drives[0]['id']}")
    assert gone.status_code == 409 and str(fit_id) in gone.json()["detail"][0]["msg"]
    bands = client.get(f"/api/gp-fits/{fit_id}/bands", params={"points": 200}).json()
    assert len(bands["s_m"]) == 200 and bands["z"] == pytest.approx(2.576, abs=1e-3)
    lo, hi = np.array(bands["V"]["lower"]), np.array(bands["V"]["upper"])
    assert np.all(lo <= np.array(bands["V"]["mean"])) and np.all(hi >= lo)
    smp = client.get(f"/api/gp-fits/{fit_id}/samples", params={"n": 3, "points": 100}).json()
    d = np.array(smp["D"])
    assert d.shape == (3, 100)
    # Bounded samples stay inside the band (checked at the thinned stations).
    dband = client.get(f"/api/gp-fits/{fit_id}/bands", params={"points": 100}).json()["D"]
    assert np.all(d >= np.array(dband["lower"]) - 1e-9) and np.all(
        d <= np.array(dband["upper"]) + 1e-9
    )
    assert client.get("/api/gp-fits/424242/bands").status_code == 404
