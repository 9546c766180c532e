from __future__ import annotations

from collections.abc import Iterator

import pytest
from fastapi.testclient import TestClient

from backend.app import create_app
from backend.settings import Settings
from tests.db import fixtures

# Shared fixtures of the service tests; the API tests run on SQLite and on PostgreSQL.
db = fixtures.db
db_url = fixtures.any_db_url

TOKEN = "test-token-0123456789abcdef"


@pytest.fixture
def settings(db_url: str) -> Settings:
    return Settings(
        db_url=db_url, admin_token=TOKEN, cors_origins=[], max_body_bytes=2 * 1024 * 1024
    )


@pytest.fixture
def client(settings: Settings) -> Iterator[TestClient]:
    app = create_app(settings)
    with TestClient(app, headers={"Authorization": f"Bearer {TOKEN}"}) as c:
        yield c


@pytest.fixture
def anon(settings: Settings) -> Iterator[TestClient]:
    with TestClient(create_app(settings)) as c:
        yield c
