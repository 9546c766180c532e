"""Fixtures for the whole test tree."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests import pg


@pytest.fixture(scope="session")
def pg_server() -> Iterator[pg.PgServer]:
    """One throwaway PostgreSQL server for the session, with a migrated template database.

    Skipped where PostgreSQL is not installed (`make setup` and `.ci/run` install it), unless
    DRIVELAB_TEST_POSTGRES=required, which turns a missing server into a failure.
    """
    if pg.pg_bin() is None:
        if pg.required():
            pytest.fail("PostgreSQL is not installed and DRIVELAB_TEST_POSTGRES=required")
        pytest.skip("PostgreSQL is not installed (make setup installs it)")
    server = pg.start()
    try:
        pg.make_template(server)
        yield server
    finally:
        server.stop()
