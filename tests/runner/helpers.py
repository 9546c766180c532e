from __future__ import annotations

import time
from collections.abc import Callable

from db import Database, queue
from db.models import Job

TEST_KINDS = "tests.runner.kinds"


def enqueue_work(db: Database, n: int = 1, **params: object) -> list[int]:
    with db.write() as s:
        return [queue.enqueue(s, "test-work", dict(params)).id for _ in range(n)]


def job(db: Database, job_id: int) -> Job:
    with db.read() as s:
        j = s.get(Job, job_id)
        assert j is not None
        return j


def wait_for(pred: Callable[[], bool], timeout: float = 30.0, every: float = 0.05) -> None:
    """A functional timeout (not a speed assertion): fail only if it never happens."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return
        time.sleep(every)
    raise AssertionError(f"condition not met within {timeout} s")
