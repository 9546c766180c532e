"""The dashboard in a real browser, against a real `drivelab serve` (tests/browser/conftest.py).

One server, one browser for the module. The tests that need the worker (demos, a GP fit, a
training) stay in the default run because they are small: the demos and the fit are one
synthetic participant's two rounds on the shorter track (`TINY_PLACE`), queued when the
module starts so that the worker makes them while the first tests run, and the training
writes an update every few seconds. They wait on the page's own signals (`body[data-ready]`,
the chart's point count), never on fixed sleeps.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable, Iterator
from typing import Any

import httpx
import pytest

from tests.browser.conftest import LiveServer, screenshot, watched_page

WAIT_S = 300.0  # the bound of a wait, not its expected time (seconds on a quiet machine)
# The shorter of the two tracks (3.2 km): one participant's two rounds fit in seconds.
TINY_PLACE = {"track": "gen314", "layout": "paper17"}
PAGES = ["/overview", "/new", "/compare", "/human", "/demos"]


def _wait(check: Callable[[], Any], what: str, timeout_s: float = WAIT_S) -> Any:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = check()
        if value:
            return value
        time.sleep(0.25)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


@pytest.fixture(scope="module")
def api(live_server: LiveServer) -> Iterator[httpx.Client]:
    with httpx.Client(
        base_url=live_server.url,
        headers={"Authorization": f"Bearer {live_server.token}"},
        timeout=30,
    ) as c:
        yield c


@pytest.fixture(scope="module")
def dash_context(browser: Any, live_server: LiveServer) -> Iterator[Any]:
    """A signed-in context whose embedded 3D view (helper D's, tested there) is a blank page:
    software WebGL on two busy cores would slow every page here to a crawl."""
    context = browser.new_context(base_url=live_server.url, viewport={"width": 1280, "height": 860})
    context.route(
        f"http://127.0.0.1:{live_server.scene_port}/**",
        lambda route: route.fulfill(
            status=200, content_type="text/html", body="<!doctype html><title>3D view</title>"
        ),
    )
    r = context.request.post("/api/session", data={"token": live_server.token})
    assert r.status == 200, r.text()
    try:
        yield context
    finally:
        context.close()


@pytest.fixture
def dash_page(dash_context: Any) -> Iterator[Any]:
    page = watched_page(dash_context)
    try:
        yield page
        page.watch.check()
    finally:
        page.close()


@pytest.fixture(scope="module", autouse=True)
def queued_fit(api: httpx.Client) -> dict[str, int]:
    """Tiny synthetic demos and their GP fit, queued as the module starts (autouse), so that
    the worker makes them while the first tests run; `gp_fit` waits for them."""
    demos = api.post(
        "/api/jobs",
        json={
            "kind": "demos",
            "params": {"participants": 1, "rounds": 2, "practice_rounds": 0, **TINY_PLACE},
        },
    )
    assert demos.status_code == 201, demos.text
    fit = api.post(
        "/api/jobs",
        json={"kind": "gp-fit", "params": TINY_PLACE, "after_job_id": demos.json()["id"]},
    )
    assert fit.status_code == 201, fit.text
    return {"demos": demos.json()["id"], "fit": fit.json()["id"]}


@pytest.fixture(scope="module")
def gp_fit(api: httpx.Client, queued_fit: dict[str, int]) -> int:
    def done() -> dict[str, Any] | None:
        job = api.get(f"/api/jobs/{queued_fit['fit']}").json()
        assert job["status"] not in ("failed", "cancelled"), api.get(
            f"/api/jobs/{queued_fit['fit']}/logs"
        ).text
        return job if job["status"] == "succeeded" else None

    job = _wait(done, "the demos and their GP fit")
    return int(job["result"]["gp_fit_id"])


def _leaks(page: Any, token: str) -> list[str]:
    found = []
    if token in page.url:
        found.append(f"URL {page.url}")
    if token in page.content():
        found.append(f"HTML of {page.url}")
    storage = page.evaluate(
        "() => JSON.stringify([Object.entries(localStorage), Object.entries(sessionStorage),"
        " document.cookie])"
    )
    if token in storage:
        found.append(f"storage or readable cookies of {page.url}")
    return found


def test_sign_in_page_then_sign_out(browser: Any, live_server: LiveServer) -> None:
    context = browser.new_context(base_url=live_server.url)
    page = watched_page(context)
    page.watch.allow(401)  # the wrong token, on purpose
    try:
        page.goto("/demos?driver=x")
        page.wait_for_url(re.compile(r"/\?next="))  # no session: to the sign-in page
        assert page.locator("input[type=password]").is_visible()
        page.fill("#token", "not-the-token-0123456789")
        page.click("button[type=submit]")
        page.wait_for_selector("#token-error:text('wrong admin token')")
        page.fill("#token", live_server.token)
        page.click("button[type=submit]")
        page.wait_for_url(re.compile(r"/demos\?driver=x$"))  # back where it was going
        page.wait_for_selector("body[data-ready]")
        cookies = {c["name"]: c for c in context.cookies()}
        assert (
            cookies["drivelab_session"]["httpOnly"]
            and cookies["drivelab_session"]["sameSite"] == "Strict"
        )
        assert cookies["drivelab_session"]["value"] != live_server.token
        assert _leaks(page, live_server.token) == []
        page.goto("/")
        page.wait_for_url(re.compile(r"/overview$"))  # signed in: `/` goes on
        page.click("button.sign-out")
        page.wait_for_url(re.compile(r"/$"))
        assert page.locator("input[type=password]").is_visible()
        assert context.request.get("/api/runs").status == 401
        page.watch.check()
    finally:
        context.close()


def test_pages_load_clean_on_an_empty_database(dash_page: Any, live_server: LiveServer) -> None:
    page = dash_page
    for path in PAGES:
        page.goto(path)
        page.wait_for_selector("body[data-ready]")  # the page finished loading and is live
        assert page.locator("header.shell nav a[href='/overview']").count() == 1
        assert _leaks(page, live_server.token) == []
    page.goto("/overview")
    page.wait_for_selector("#runs .empty")
    assert "Create a run" in page.inner_text("#runs")


def test_bad_form_value_shows_the_api_message(dash_page: Any) -> None:
    page = dash_page
    page.watch.allow(422)
    page.goto("/new")
    page.fill("#demos-participants", "99")
    page.click("#demos-form button[type=submit]")
    error = page.locator("#demos-form .field[data-field=participants] .field-error")
    error.wait_for()
    page.wait_for_selector("#demos-form .field[data-field=participants] .field-error:not(:empty)")
    assert "less than or equal to" in error.inner_text()
    # A run form field nested in the config names its field too.
    page.select_option("#run-experiment", "__new__")
    page.fill("#run-experiment-name", "forms-test")
    page.fill("#run-total_steps", "0")
    page.fill("#run-name", "bad")
    page.click("#run-form button[type=submit]")
    page.wait_for_selector("#run-form .field[data-field=total_steps] .field-error:not(:empty)")


def test_csv_upload_with_a_bad_line_shows_the_line(dash_page: Any, api: httpx.Client) -> None:
    page = dash_page
    page.watch.allow(422)
    header = (
        "driver,source,track,layout,layout_seed,round,practice,t_s,s_m,lap,x_m,y_m,"
        "heading_rad,D_m,V_kmh,steering,torque"
    )
    good = "pat,person,paper,paper17,0,1,0,0.0,0.0,0,0.0,0.0,0.0,3.0,60.0,0.0,0.1"
    bad = "pat,person,paper,paper17,0,1,0,0.1,1.7,0,1.7,0.0,0.0,3.0,fast,0.0,0.1"
    page.goto("/demos")
    page.wait_for_selector("body[data-ready]")
    page.set_input_files(
        "#csv-file",
        files=[
            {
                "name": "bad.csv",
                "mimeType": "text/csv",
                "buffer": f"{header}\n{good}\n{bad}\n".encode(),
            }
        ],
    )
    page.click("#upload-form button[type=submit]")
    page.wait_for_selector("#upload-error span")
    message = page.inner_text("#upload-error")
    assert "line 3" in message and "V_kmh" in message, message
    assert api.get("/api/drives", params={"driver": "pat"}).json()["total"] == 0


def test_gp_panel_draws_its_band(dash_page: Any, gp_fit: int) -> None:
    page = dash_page
    page.goto(f"/human?fit={gp_fit}")
    page.wait_for_selector("body[data-ready]", timeout=WAIT_S * 1000)
    assert not page.watch.problems, page.watch.problems
    page.wait_for_function("() => window.__drivelab?.panels?.V?.uplot")
    band = page.evaluate(
        """() => ['D', 'V'].map((k) => {
            const u = window.__drivelab.panels[k].uplot;
            const [x, up, lo] = u.data;
            const pairs = x.map((_, i) => [up[i], lo[i]])
                .filter(([a, b]) => a != null && b != null);
            return {bands: u.bands.length, n: pairs.length,
                    ordered: pairs.every(([a, b]) => a > b), width: u.width};
        })"""
    )
    for panel in band:
        assert panel["bands"] == 1 and panel["n"] >= 100 and panel["ordered"], band
    # The band's fill is on the canvas: count pixels of its translucent blue.
    filled = page.evaluate(
        """() => {
            const c = document.querySelector('#panel-D canvas');
            const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
            let n = 0;
            for (let i = 0; i < d.length; i += 4)
                if (d[i + 2] > d[i] + 100 && d[i + 3] > 15 && d[i + 3] < 90) n++;
            return n / (c.width * c.height);
        }"""
    )
    assert filled > 0.005, filled  # none without the band
    screenshot(page, "human", full_page=False)
    page.click("#samples")
    page.wait_for_function(
        "() => window.__drivelab.panels.D.series"
        ".filter((s) => s.startsWith('sample')).length === 100"
    )


def test_run_from_the_form_trains_live_and_cancels_from_the_page(
    dash_page: Any, api: httpx.Client, gp_fit: int, live_server: LiveServer
) -> None:
    page = dash_page
    page.goto("/new")
    page.wait_for_selector("body[data-ready]")
    page.select_option("#run-experiment", "__new__")
    page.fill("#run-experiment-name", "browser-test")
    page.fill("#run-name", "tiny")
    page.fill("#run-total_steps", "200000")
    page.fill("#run-num_envs", "2")
    page.select_option("#run-track", TINY_PLACE["track"])
    page.select_option("#run-layout", TINY_PLACE["layout"])
    page.select_option("#run-gp_fit_id", str(gp_fit))
    page.click("details.advanced summary")
    # Small fixed batches: an update every few seconds, so that the curve grows quickly.
    for name, value in (("batch_size", "128"), ("minibatch_size", "64"), ("update_epochs", "1")):
        page.fill(f"#ov-{name}", value)
    page.select_option("#ov-dynamic_batch", "false")
    page.select_option("#ov-update_on_completed_rounds", "false")
    page.click("#run-form button[type=submit]")
    page.wait_for_url(re.compile(r"/run\?id=\d+$"))
    run_id = int(page.url.rsplit("=", 1)[1])

    job_id = api.get(f"/api/runs/{run_id}").json()["job_id"]

    def points() -> int:
        # A failed training fails the test at once, with its error, not after the timeout.
        job = api.get(f"/api/jobs/{job_id}").json()
        assert job["status"] not in ("failed", "cancelled"), job.get("error")
        return page.evaluate(
            "() => window.__drivelab?.charts?.get('charts/SPS')?.chart.length ?? 0"
        )

    first = _wait(points, "the first training update on the page")
    _wait(lambda: points() >= first + 2, "the curve to grow live")  # no reload in between
    assert page.locator(".chart-card[data-metric='charts/episodic_return']").count() == 1
    screenshot(page, "run", full_page=False)

    page.click("#cancel-run")
    _wait(lambda: api.get(f"/api/jobs/{job_id}").json()["status"] == "cancelled", "the cancel")
    page.wait_for_selector("#title .status-cancelled")
    stopped = api.get(f"/api/runs/{run_id}").json()["last_step"]
    time.sleep(1.5)
    assert api.get(f"/api/runs/{run_id}").json()["last_step"] == stopped

    page.goto("/overview")
    row = page.locator(f"#runs tr[data-key='{run_id}']")
    row.wait_for()
    assert "tiny" in row.inner_text() and "cancelled" in row.inner_text()
    screenshot(page, "overview")


def test_pages_load_clean_with_data(
    dash_page: Any, api: httpx.Client, live_server: LiveServer
) -> None:
    page = dash_page
    run_id = api.get("/api/runs").json()["items"][0]["id"]
    for path in [*PAGES, f"/run?id={run_id}", f"/compare?runs={run_id}"]:
        page.goto(path)
        page.wait_for_selector("body[data-ready]")
        assert _leaks(page, live_server.token) == []


def test_demos_page_embeds_the_3d_view_and_a_picked_drive_goes_to_it(
    dash_page: Any, api: httpx.Client, gp_fit: int, live_server: LiveServer
) -> None:
    """Issue 11: the demos page embeds the viser view; "Map" on a drive shows it there too."""
    page = dash_page
    page.goto("/demos")
    page.wait_for_selector("body[data-ready]")
    frame = page.wait_for_selector("#scene-view iframe")
    assert frame.get_attribute("src") == f"http://127.0.0.1:{live_server.scene_port}/"
    row = page.locator("#drives tbody tr").first
    drive_id = int(row.get_attribute("data-key"))
    with page.expect_response(lambda r: r.url.endswith("/api/scene/selection")) as answer:
        row.get_by_role("button", name="Map").click()
    assert answer.value.status == 200
    page.wait_for_selector(f"#map[data-drawn='{drive_id}']")
    assert api.get("/api/scene").json()["selection"] == {"kind": "drive", "id": drive_id}
    page.wait_for_selector(f"#scene-caption:has-text('Drive #{drive_id}')")
