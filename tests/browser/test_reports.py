"""The dashboard's reports page (web/reports.html): lists what `drivelab reproduce`
published, newest first, each row linked to its report page."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from tests.browser.conftest import LiveServer


def _publish(home: Path, name: str, made_at: str, measured: int) -> None:
    folder = home / "reports" / name
    folder.mkdir(parents=True, exist_ok=True)
    head = f"<!doctype html><title>{name}</title><link rel=icon href='data:,'>"
    (folder / "report.html").write_text(f"{head}<h1>{name}</h1>")
    claims = [{"id": f"c{k}", "status": "measured" if k < measured else "not run"}
              for k in range(3)]  # fmt: skip
    doc = {"title": f"Study {name}", "profile": {"name": "quick"}, "made_at": made_at,
           "total_seconds": 258.0, "claims": claims, "synthetic": True}  # fmt: skip
    (folder / "report.json").write_text(json.dumps(doc))


def test_reports_page_lists_and_opens_reports(signed_in_page: Any, live_server: LiveServer) -> None:
    _publish(live_server.home, "rep-old", "2026-12-15T09:00:00Z", 1)
    _publish(live_server.home, "rep-new", "2026-12-16T09:00:00Z", 2)
    page = signed_in_page
    page.goto("/reports/")  # the old address redirects to the page
    page.wait_for_selector("body[data-ready]")
    assert page.url.endswith("/reports")
    rows = page.locator("#reports tbody tr")
    keys = [rows.nth(k).get_attribute("data-key") for k in range(rows.count())]
    assert keys.index("rep-new") < keys.index("rep-old")  # newest first
    row = page.locator("#reports tr[data-key='rep-new']")
    assert "2 of 3" in row.inner_text() and "synthetic" in row.inner_text()
    assert page.locator(".shell .pill.synthetic").is_visible()
    assert page.locator("nav a[aria-current='page']").inner_text() == "Reports"
    row.get_by_role("link", name="Study rep-new").click()
    page.wait_for_url("**/reports/rep-new/report.html")
    assert page.locator("h1").inner_text() == "rep-new"
