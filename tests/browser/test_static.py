"""The npm libraries are served only from the folders the pages load (backend/static.py):
no browser needed, the app's routes in-process."""

from __future__ import annotations

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient

from backend import static


@pytest.fixture(scope="module")
def client() -> TestClient:
    app = FastAPI()
    static.install(app)
    return TestClient(app)


@pytest.mark.parametrize(
    "path",
    [
        "/lib/three/build/three.module.js",
        "/lib/three/build/three.core.js",  # three.module.js imports it
        "/lib/uplot/dist/uPlot.esm.js",
        "/lib/uplot/dist/uPlot.min.css",
    ],
)
def test_what_the_pages_load_is_served(client: TestClient, path: str) -> None:
    r = client.get(path)
    assert r.status_code == 200, path
    assert r.headers["content-type"].startswith(("text/javascript", "text/css"))


@pytest.mark.parametrize(
    "path",
    [
        "/lib/three/examples/jsm/controls/OrbitControls.js",  # exists on disk, not served
        "/lib/three/package.json",
        "/lib/three/README.md",
        "/lib/uplot/src/uPlot.js",
        "/lib/three/build/../examples/jsm/controls/OrbitControls.js",
        "/lib/three/build/",
        "/lib/left-pad/index.js",  # not a dependency of web/package.json
    ],
)
def test_the_rest_of_node_modules_is_not(client: TestClient, path: str) -> None:
    assert client.get(path).status_code == 404, path


def test_the_examples_exist_on_disk() -> None:
    """Else the 404 above would prove nothing."""
    root = static.WEB_DIR / "node_modules"
    assert (root / "three" / "examples" / "jsm" / "controls" / "OrbitControls.js").is_file()
    assert (root / "three" / "package.json").is_file()
