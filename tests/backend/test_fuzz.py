"""Fuzz every documented operation from the OpenAPI schema: no input may cause a 500.

Bounded: a fixed number of examples per operation, derandomised so a failure reproduces.
The SSE stream is left out (it does not end by itself); its parameters are tested in
test_sse.py.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import response_schema_conformance

from backend.app import create_app
from backend.settings import Settings
from db import queue
from tests.backend.conftest import TOKEN

AUTH = {"Authorization": f"Bearer {TOKEN}"}


# Built at import: schemathesis parametrises at collection time (its fixture-based loader
# does not work with this pytest). The folder goes away when the interpreter exits.
_TMP = tempfile.TemporaryDirectory(prefix="drivelab-fuzz-")


def _app() -> object:
    from backend.crud import create_experiment, create_run
    from backend.schemas import RunIn

    app = create_app(
        Settings(
            db_url=f"sqlite:///{Path(_TMP.name) / 'fuzz.db'}",
            admin_token=TOKEN,
            max_body_bytes=4096,
        )
    )
    # A few rows, so that small ids sometimes exist and the 200 paths are fuzzed too.
    with app.state.db.write() as s:
        exp = create_experiment(s, "fuzz")
        create_run(s, exp.id, RunIn(name="r"))
        queue.enqueue(s, "demos", {})
    return app


schema = schemathesis.openapi.from_asgi("/openapi.json", _app())
schema = schema.exclude(path="/api/events")


@schema.parametrize()
@settings(
    max_examples=15,
    deadline=None,
    derandomize=True,
    suppress_health_check=list(HealthCheck),
)
def test_no_request_makes_a_server_error(case: schemathesis.Case) -> None:
    # call_and_validate raises when a check fails; the status is asserted here as well.
    response = case.call_and_validate(
        headers=AUTH, checks=[not_a_server_error, response_schema_conformance]
    )
    assert response.status_code < 500
