"""The browser session: cookie exchange, CSRF on mutating calls, sign-out, pages."""

from __future__ import annotations

from fastapi.testclient import TestClient

from backend.session import CSRF_COOKIE, SESSION_COOKIE
from tests.backend.conftest import TOKEN


def _sign_in(anon: TestClient) -> str:
    r = anon.post("/api/session", json={"token": TOKEN})
    assert r.status_code == 200, r.text
    return r.json()["csrf"]


def test_sign_in_sets_httponly_strict_cookie_and_hides_the_token(anon: TestClient) -> None:
    r = anon.post("/api/session", json={"token": TOKEN})
    assert r.status_code == 200
    cookies = r.headers.get_list("set-cookie")
    session = next(c for c in cookies if c.startswith(SESSION_COOKIE + "="))
    csrf = next(c for c in cookies if c.startswith(CSRF_COOKIE + "="))
    assert "HttpOnly" in session and "SameSite=strict" in session
    assert "HttpOnly" not in csrf and "SameSite=strict" in csrf
    assert TOKEN not in r.text and all(TOKEN not in c for c in cookies)
    assert r.json()["csrf"] == anon.cookies[CSRF_COOKIE]
    assert anon.get("/api/runs").status_code == 200
    assert anon.get("/api/session").json()["csrf"] == r.json()["csrf"]


def test_wrong_token_names_the_field(anon: TestClient) -> None:
    r = anon.post("/api/session", json={"token": "wrong-token-0123456789"})
    assert r.status_code == 401
    assert r.json()["detail"][0]["loc"] == ["body", "token"]
    assert SESSION_COOKIE not in anon.cookies
    assert anon.get("/api/runs").status_code == 401


def test_mutating_call_without_csrf_header_is_refused(anon: TestClient) -> None:
    csrf = _sign_in(anon)
    r = anon.post("/api/experiments", json={"name": "e1"})
    assert r.status_code == 403
    assert r.json()["detail"][0]["loc"] == ["header", "x-csrf-token"]
    r = anon.post("/api/experiments", json={"name": "e1"}, headers={"X-CSRF-Token": "forged"})
    assert r.status_code == 403
    r = anon.post("/api/experiments", json={"name": "e1"}, headers={"X-CSRF-Token": csrf})
    assert r.status_code == 201, r.text


def test_sign_out_ends_the_session_everywhere(anon: TestClient, settings) -> None:  # type: ignore[no-untyped-def]
    csrf = _sign_in(anon)
    stolen = anon.cookies[SESSION_COOKIE]
    assert anon.delete("/api/session").status_code == 403  # CSRF needed while it is live
    assert anon.delete("/api/session", headers={"X-CSRF-Token": csrf}).status_code == 204
    assert anon.get("/api/runs").status_code == 401
    # The old cookie, replayed, opens nothing: the row is gone from the database.
    from backend.app import create_app

    with TestClient(create_app(settings), cookies={SESSION_COOKIE: stolen}) as other:
        assert other.get("/api/runs").status_code == 401
        assert other.get("/", follow_redirects=False).status_code != 303


def test_bearer_still_works_and_sse_takes_the_cookie(client: TestClient, anon: TestClient) -> None:
    assert client.post("/api/experiments", json={"name": "bearer"}).status_code == 201
    _sign_in(anon)
    with anon.stream("GET", "/api/events?duration_s=0.3") as r:
        assert r.status_code == 200
        assert "event: hello" in r.read().decode()


def test_pages_and_libraries_are_served(anon: TestClient) -> None:
    r = anon.get("/")
    assert r.status_code == 200 and 'type="password"' in r.text
    assert (
        anon.get("/lib/uplot/dist/uPlot.esm.js")
        .headers["content-type"]
        .startswith("text/javascript")
    )
    assert anon.get("/lib/uplot/../../../backend/auth.py").status_code == 404
    assert anon.get("/lib/left-pad/index.js").status_code == 404
    assert anon.get("/js/lib/api.js").status_code == 200
    assert anon.get("/no-such-page").status_code == 404
    _sign_in(anon)
    r = anon.get("/", follow_redirects=False)
    assert r.status_code == 303 and r.headers["location"] == "/overview"
    assert anon.get("/overview").status_code == 200
