"""Copy a report to `$DRIVELAB_HOME/reports/<name>/`, where the dashboard lists it
(`backend/routes/reports.py`): report.html, report.json and the PNGs, nothing else."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

REPORTS_DIR = "reports"
NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,99}$")  # what the route accepts
PUBLISHED_SUFFIXES = (".html", ".json", ".png")


def data_home() -> Path:
    """$DRIVELAB_HOME, as the pipeline's one reader of it (`workers.pipeline.cache`) has it."""
    from workers.pipeline.cache import cache_dir

    return cache_dir(REPORTS_DIR).parent.parent


def reports_home() -> Path:
    return data_home() / REPORTS_DIR


def report_name(out: Path) -> str:
    """The folder's name, made safe for a URL path segment."""
    name = re.sub(r"[^A-Za-z0-9_.-]+", "-", out.resolve().name).strip("-.") or "report"
    return name[:100]


def publish(out: Path) -> Path | None:
    """The published folder, or None when `out` already is one."""
    home = reports_home()
    src = out.resolve()
    if src.parent == home.resolve():
        return None
    dest = home / report_name(out)
    dest.mkdir(parents=True, exist_ok=True)
    for f in src.iterdir():
        if f.is_file() and f.suffix in PUBLISHED_SUFFIXES and f.name != "results.json":
            shutil.copyfile(f, dest / f.name)
    return dest
