"""GET /api/reports, /reports/ and /reports/{name}/{file}: the published study reports,
admin only, and never a file outside the reports folder."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from backend.app import create_app
from backend.settings import Settings
from tests.backend.conftest import TOKEN
from tests.db import fixtures

db_url = fixtures.db_url  # SQLite in a temporary DRIVELAB_HOME: the data folder is there

PNG = b"\x89PNG\r\n\x1a\n" + b"\0" * 64


@pytest.fixture
def app_and_root(
    db_url: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> Iterator[tuple[TestClient, TestClient, Path]]:
    import backend.routes.reports as reports

    monkeypatch.setattr(reports, "SHIPPED_REPORTS", tmp_path / "shipped")  # none by default
    app = create_app(Settings(db_url=db_url, admin_token=TOKEN))
    root = Path(app.state.db.data_dir) / "reports"
    with (
        TestClient(app, headers={"Authorization": f"Bearer {TOKEN}"}) as admin,
        TestClient(app) as anon,
    ):
        yield admin, anon, root


def make_report(root: Path, name: str, made_at: str) -> Path:
    folder = root / name
    folder.mkdir(parents=True)
    (folder / "report.html").write_text("<!doctype html><p>report</p>")
    claims = [{"id": "a", "status": "measured"}, {"id": "b", "status": "not measured"}]
    doc = {"title": "t", "profile": {"name": "quick"}, "made_at": made_at,
           "total_seconds": 12.5, "claims": claims, "synthetic": True}  # fmt: skip
    (folder / "report.json").write_text(json.dumps(doc))
    (folder / "fig7.png").write_bytes(PNG)
    return folder


def test_lists_and_serves_reports(app_and_root) -> None:
    admin, _, root = app_and_root
    assert admin.get("/api/reports").json() == {"items": []}
    make_report(root, "quick-1", "2026-12-16T09:00:00Z")
    make_report(root, "quick-2", "2026-12-16T10:00:00Z")
    (root / "not-a-report").mkdir()  # no report.html: left out
    items = admin.get("/api/reports").json()["items"]
    assert [i["name"] for i in items] == ["quick-2", "quick-1"]  # newest first
    assert items[0]["claims_measured"] == 1 and items[0]["claims_total"] == 2
    assert items[0]["url"] == "/reports/quick-2/report.html" and items[0]["synthetic"]
    page = admin.get(items[0]["url"])
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    assert "script-src" not in page.headers["content-security-policy"]
    png = admin.get("/reports/quick-2/fig7.png")
    assert png.status_code == 200 and png.content == PNG
    assert png.headers["content-type"] == "image/png"
    listing = admin.get("/reports/", follow_redirects=False)  # the dashboard's page now
    assert listing.status_code == 308 and listing.headers["location"] == "/reports"


def test_admin_only(app_and_root) -> None:
    _, anon, root = app_and_root
    make_report(root, "quick-1", "2026-12-16T09:00:00Z")
    for url in ("/api/reports", "/reports/", "/reports/quick-1/report.html"):
        assert anon.get(url).status_code == 401, url


def test_no_path_traversal(app_and_root, tmp_path: Path) -> None:
    admin, _, root = app_and_root
    folder = make_report(root, "quick-1", "2026-12-16T09:00:00Z")
    secret = root.parent / "secret.html"
    secret.write_text("TOP-SECRET-CONTENT")
    (folder / "notes.txt").write_text("not a report file")
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "report.html").write_text("OUTSIDE-CONTENT")
    (root / "linked").symlink_to(outside)  # a link out of the folder
    (folder / "leak.html").symlink_to(secret)
    for url in (
        "/reports/quick-1/..%2F..%2Fsecret.html",
        "/reports/..%2Fsecret.html/x.html",
        "/reports/quick-1/%2E%2E%2Fsecret.html",
        "/reports/../secret.html",
        "/reports/.hidden/report.html",
        "/reports/quick-1/notes.txt",
        "/reports/linked/report.html",
        "/reports/quick-1/leak.html",
        "/reports/missing/report.html",
    ):
        r = admin.get(url)
        assert r.status_code == 404, (url, r.status_code)
        assert "TOP-SECRET" not in r.text and "OUTSIDE-CONTENT" not in r.text
    assert "linked" not in [i["name"] for i in admin.get("/api/reports").json()["items"]]


def test_shipped_reports_are_listed_and_served(app_and_root, tmp_path: Path) -> None:
    admin, anon, root = app_and_root
    shipped = tmp_path / "shipped"
    make_report(shipped, "compare-1", "2026-12-16T11:00:00Z")
    make_report(shipped, "quick-1", "2026-12-16T08:00:00Z")
    (shipped / "quick-1" / "only-shipped.png").write_bytes(PNG)
    make_report(root, "quick-1", "2026-12-16T09:00:00Z")  # published: wins over the shipped
    items = admin.get("/api/reports").json()["items"]
    assert [(i["name"], i["made_at"]) for i in items] == [
        ("compare-1", "2026-12-16T11:00:00Z"), ("quick-1", "2026-12-16T09:00:00Z")]  # fmt: skip
    assert admin.get("/reports/compare-1/fig7.png").content == PNG
    # A name is one folder: the published quick-1 does not lend the shipped one's files.
    assert admin.get("/reports/quick-1/only-shipped.png").status_code == 404
    assert anon.get("/reports/compare-1/report.html").status_code == 401


def test_the_repositorys_shipped_reports_are_whole() -> None:
    """Each committed report lists (page + JSON), says it is synthetic and has its figures."""
    import backend.routes.reports as reports

    items = reports.list_reports(reports.SHIPPED_REPORTS)
    assert items, "workers/reproduce/published/ holds the README's study reports"
    for item in items:
        assert item.synthetic and item.claims_measured > 0
        doc = json.loads((reports.SHIPPED_REPORTS / item.name / "report.json").read_text())
        for png in filter(None, doc["figures"].values()):
            assert (reports.SHIPPED_REPORTS / item.name / png).is_file(), png
