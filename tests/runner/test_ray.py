"""`drivelab worker --ray ADDRESS` against a local Ray instance started by the test."""

from __future__ import annotations

import collections
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy import select

from db import Database, queue
from db.models import Job
from tests.runner.helpers import TEST_KINDS, enqueue_work

ray = pytest.importorskip("ray")
REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def cluster() -> Iterator[str]:
    ray.init(num_cpus=2, include_dashboard=False, logging_level="WARNING", log_to_driver=False)
    try:
        yield ray.get_runtime_context().gcs_address
    finally:
        ray.shutdown()


def test_ray_worker_runs_each_job_once_and_writes_results_back(
    cluster: str, db: Database, db_url: str, tmp_path: Path
) -> None:
    out = tmp_path / "ran.txt"
    ids = enqueue_work(db, 12, out=str(out), seconds=0.05)
    [failing] = enqueue_work(db, 1, fail=True)
    with db.write() as s:
        crashing = queue.enqueue(s, "test-work", {"crash": True}, max_attempts=2).id
    env = {
        **os.environ,
        "DRIVELAB_JOB_MODULES": TEST_KINDS,
        "PYTHONPATH": str(REPO),
        "DRIVELAB_DB_URL": db_url,
    }
    proc = subprocess.run(
        [sys.executable, "-m", "workers.cli.main", "worker", "--ray", cluster, "-n", "2",
         "--exit-when-idle"],
        env=env,
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=240,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    counts = collections.Counter(int(line.split()[0]) for line in out.read_text().splitlines())
    assert sorted(counts) == ids and set(counts.values()) == {1}
    with db.read() as s:
        jobs = {j.id: j for j in s.scalars(select(Job))}
    assert all(jobs[i].status == "succeeded" and jobs[i].result == {"job": i} for i in ids)
    assert all(jobs[i].worker_id and jobs[i].worker_id.startswith("ray:") for i in ids)
    assert jobs[failing].status == "failed" and "asked to fail" in jobs[failing].error
    # A task whose process died is requeued at once, until its attempts are used up.
    assert jobs[crashing].status == "failed" and jobs[crashing].attempts == 2
    assert "ray task failed" in jobs[crashing].error
