"""The study reports of `drivelab reproduce`, for the dashboard.

`drivelab reproduce` publishes each report to `reports/<name>/` of the data folder
(report.html, report.json, *.png). `GET /api/reports` lists them (the dashboard's page
`/reports`, web/reports.html, shows that list; `/reports/` redirects there),
`GET /reports/{name}/{file}` serves one file. The reports of the studies that the README
cites are committed in `workers/reproduce/published/` and listed beside them, so that a
fresh clone's dashboard shows them (a published report of the same name wins). Only those three
kinds of file, only names of letters, digits, `_`, `.`, `-` (no leading dot), and only
files that resolve inside the reports folder: no path traversal, no link out. Admin only,
like every other route here (the browser's session cookie works).
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

from fastapi import APIRouter, Request
from fastapi.responses import FileResponse, RedirectResponse
from pydantic import BaseModel

from backend.errors import not_found, responses

router = APIRouter(tags=["reports"])

REPORTS_DIR = "reports"  # inside the data folder; workers/reproduce/publish.py writes there
NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,99}$")
MEDIA_TYPES = {".html": "text/html; charset=utf-8", ".png": "image/png",
               ".json": "application/json"}  # fmt: skip
# A report is our own page, but it is served on the API's origin: it may show its images
# and its inline style, nothing else (no script, no request elsewhere).
REPORT_CSP = "default-src 'none'; img-src 'self' data:; style-src 'unsafe-inline'"


class ReportOut(BaseModel):
    name: str
    title: str
    profile: str | None
    made_at: str | None
    total_seconds: float | None
    claims_total: int
    claims_measured: int
    synthetic: bool
    url: str


class ReportList(BaseModel):
    items: list[ReportOut]


# Committed with the repository: read here as files, not imported (the API process imports
# nothing of workers/ that loads the learner).
SHIPPED_REPORTS = Path(__file__).resolve().parents[2] / "workers" / "reproduce" / "published"


def reports_root(request: Request) -> Path:
    return Path(request.app.state.db.data_dir) / REPORTS_DIR


def reports_roots(request: Request) -> list[Path]:
    """Where reports are looked for, first match wins: the data folder, then the shipped."""
    return [reports_root(request), SHIPPED_REPORTS]


def _inside(root: Path, *parts: str) -> Path | None:
    """root/parts if every part is a plain name and the file resolves inside root."""
    if not all(NAME_RE.match(p) for p in parts):
        return None
    path = root.joinpath(*parts)
    try:
        real, base = path.resolve(strict=True), root.resolve(strict=True)
    except (OSError, RuntimeError):
        return None
    return real if real.is_relative_to(base) else None


def _summary(root: Path, name: str) -> ReportOut | None:
    folder = _inside(root, name)
    if folder is None or not folder.is_dir() or _inside(root, name, "report.html") is None:
        return None
    doc: dict[str, Any] = {}
    found = _inside(root, name, "report.json")
    if found is not None:
        try:
            doc = json.loads(found.read_text())
        except (OSError, ValueError):
            doc = {}
    claims = doc.get("claims") or []
    return ReportOut(
        name=name,
        title=str(doc.get("title") or name),
        profile=(doc.get("profile") or {}).get("name"),
        made_at=doc.get("made_at"),
        total_seconds=doc.get("total_seconds"),
        claims_total=len(claims),
        claims_measured=sum(1 for c in claims if c.get("status") == "measured"),
        synthetic=bool(doc.get("synthetic", True)),
        url=f"/reports/{name}/report.html",
    )


def list_reports(*roots: Path) -> list[ReportOut]:
    seen: dict[str, ReportOut] = {}
    for root in roots:
        if not root.is_dir():
            continue
        for p in sorted(root.iterdir()):
            if p.name not in seen and (summary := _summary(root, p.name)) is not None:
                seen[p.name] = summary
    return sorted(seen.values(), key=lambda r: (r.made_at or "", r.name), reverse=True)


@router.get("/api/reports", response_model=ReportList)
def get_reports(request: Request) -> ReportList:
    """The published study reports, newest first (`drivelab reproduce`)."""
    return ReportList(items=list_reports(*reports_roots(request)))


@router.get("/reports/", include_in_schema=False)
def reports_page() -> RedirectResponse:
    """The old address of the list: the dashboard's reports page."""
    return RedirectResponse("/reports", status_code=308)


@router.get("/reports/{name}/{file}", responses=responses(404), include_in_schema=False)
def report_file(request: Request, name: str, file: str) -> FileResponse:
    """One file of a report: its page, its JSON or one of its PNGs."""
    suffix = Path(file).suffix
    path = None
    if suffix in MEDIA_TYPES:
        # The first root that has the report (its page) serves its files: two folders of
        # one name are never mixed.
        for root in reports_roots(request):
            if _inside(root, name, "report.html") is not None:
                path = _inside(root, name, file)
                break
    if path is None or not path.is_file():
        raise not_found("report file", f"{name}/{file}", ["path", "file"])
    return FileResponse(
        path, media_type=MEDIA_TYPES[suffix],
        headers={"Content-Security-Policy": REPORT_CSP, "X-Content-Type-Options": "nosniff"},
    )  # fmt: skip
