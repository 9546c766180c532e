"""schemathesis on the whole API, against a live `drivelab serve`: no input may cause a 5xx,
and every status answered is one the OpenAPI schema lists for that route, with a body of
the documented shape.

Bounded: a fixed number of examples per operation, derandomised so a failure reproduces.
The schema is read from the app at collection (schemathesis parametrises then); the calls
go over HTTP to a real server process on a free loopback port. The SSE stream is left out
(it does not end by itself); its parameters are tested in test_sse.py and test_hardening.py.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from backend.app import create_app
from backend.server import free_port
from backend.settings import Settings
from tests.backend.conftest import TOKEN

AUTH = {"Authorization": f"Bearer {TOKEN}"}
# Examples per operation: a quick pass in the default suite, a deeper one marked slow.
QUICK_EXAMPLES = 4
DEEP_EXAMPLES = 40

_TMP = tempfile.TemporaryDirectory(prefix="drivelab-fuzz-schema-")
schema = schemathesis.openapi.from_asgi(
    "/openapi.json",
    create_app(Settings(db_url=f"sqlite:///{Path(_TMP.name) / 's.db'}", admin_token=TOKEN)),
)
schema = schema.exclude(path="/api/events")


def _fill(db_url: str) -> None:
    """A few rows, so that small ids exist and the 200 paths are fuzzed too."""
    from backend.crud import create_experiment, create_job, create_run
    from backend.schemas import RunIn
    from db import open_database

    db = open_database(db_url)
    try:
        with db.write() as s:
            exp = create_experiment(s, "fuzz")
            run, _ = create_run(s, exp.id, RunIn(name="r"))
            create_job(s, "demos", {})
            create_job(s, "evaluate", {"run_id": run.id})
            create_job(s, "gp-fit", {})
    finally:
        db.dispose()


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    home = tmp_path_factory.mktemp("fuzz-home")
    url = f"sqlite:///{home / 'drivelab.db'}"
    _fill(url)
    port = free_port()
    env = {
        **os.environ,
        "DRIVELAB_HOME": str(home),
        "DRIVELAB_ADMIN_TOKEN": TOKEN,
        "DRIVELAB_MAX_UPLOAD_BYTES": "65536",
    }
    env.pop("DRIVELAB_DB_URL", None)
    proc = subprocess.Popen(
        [sys.executable, "-m", "workers.cli.main", "serve", "--port", str(port), "--db", url,
         "--workers", "0", "--no-seed", "--api-processes", "1", "--scene-port", "0"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )  # fmt: skip
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 90
        while True:
            try:
                if httpx.get(f"{base}/api/health", timeout=2).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"drivelab serve did not start: {proc.stderr.read()!r}")  # type: ignore[union-attr]
            time.sleep(0.2)
        yield base
    finally:
        proc.terminate()
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10)


CHECKS = [
    not_a_server_error,
    status_code_conformance,
    content_type_conformance,
    response_schema_conformance,
]


def _check(case: schemathesis.Case, base: str) -> None:
    response = case.call_and_validate(base_url=base, headers=AUTH, checks=CHECKS)
    assert response.status_code < 500


@schema.parametrize()
@settings(
    max_examples=QUICK_EXAMPLES,
    deadline=None,
    derandomize=True,
    suppress_health_check=list(HealthCheck),
)
def test_no_server_error_and_no_undocumented_status(case: schemathesis.Case, live: str) -> None:
    _check(case, live)


@pytest.mark.slow
@schema.parametrize()
@settings(
    max_examples=DEEP_EXAMPLES,
    deadline=None,
    derandomize=True,
    suppress_health_check=list(HealthCheck),
)
def test_deeper_no_server_error_and_no_undocumented_status(
    case: schemathesis.Case, live: str
) -> None:
    _check(case, live)
