"""The API process must never load torch (DESIGN.md, Layout): a fresh interpreter checks."""

from __future__ import annotations

import subprocess
import sys

CHECK = """
import sys
import backend.app, backend.bench, backend.seed, backend.server, db.queue, db.store
import workers.jobs, workers.jobs.params, workers.runner.local
from backend.app import create_app
from backend.settings import Settings
app = create_app(Settings(db_url="sqlite://", admin_token="x" * 20))
workers.jobs.load_kinds()
# Checking a run's training options reads the learner's config class, never the learner.
from workers.jobs.params import RunConfig
RunConfig.model_validate({"overrides": {"learning_rate": 1e-4, "hidden_sizes": [64, 64]}})
heavy = sorted(m for m in ("torch", "ray") if m in sys.modules)
print(",".join(heavy))
"""


def test_api_and_job_registry_do_not_import_torch() -> None:
    out = subprocess.run(
        [sys.executable, "-c", CHECK], capture_output=True, text=True, timeout=120, check=True
    )
    assert out.stdout.strip() == "", f"the API process imported {out.stdout.strip()}"
