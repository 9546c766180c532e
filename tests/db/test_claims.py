"""The job claim under real concurrency: 8 worker processes drain 500 jobs on PostgreSQL,
where claimers race each other (SQLite serialises them with its write lock)."""

from __future__ import annotations

import pytest

from db import claim_bench
from tests import pg


@pytest.mark.slow  # 15-45 s: the default run stays under 15 minutes on 2 cores
def test_eight_workers_run_each_of_500_jobs_exactly_once(pg_server: pg.PgServer) -> None:
    url = pg_server.new_database(pg.TEMPLATE)
    try:
        out = claim_bench.run(url, workers=8, jobs=500)
    finally:
        pg_server.drop_database(url)
    assert out["store"] == "postgresql"
    assert out["statuses"] == {"succeeded": 500}
    counts = out["claimed_ids"]
    assert len(counts) == 500 and set(counts.values()) == {1}, "a job ran twice or never"
    assert out["exactly_once"]
    # The race was real: several workers took part.
    assert sum(1 for n in out["per_worker"] if n > 0) >= 2
