"""The dashboard's files: pages at `/<name>`, `/js/...`, `/css/...`, `/figures/...`, and the
npm libraries of `web/package.json` at `/lib/<package>/...` (from `web/node_modules/`), only
the folders the pages load (`LIBRARY_FOLDERS`): a package's examples and docs hold code and
links (CDN URLs among them) that no page should be able to load.

Installed after every other route, so `/api/...`, `/docs`, `/ws/...` and `/vote/...` win.
The files hold no secrets: every API call a page makes needs the session cookie.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from fastapi import FastAPI, HTTPException, Request
from fastapi.responses import FileResponse, RedirectResponse, Response

from backend import session as browser_session
from backend.session import SESSION_COOKIE

WEB_DIR = Path(__file__).resolve().parents[1] / "web"
PAGE_NAME = re.compile(r"^[a-z0-9][a-z0-9_-]{0,63}$")
FOLDERS = ("js", "css", "figures")
# The folders of each npm package that pages load; anything else in node_modules is a 404.
# three: build/three.module.js (it imports ./three.core.js); uplot: dist/ (the ES module, CSS).
LIBRARY_FOLDERS: dict[str, tuple[str, ...]] = {"three": ("build",), "uplot": ("dist",)}
SIGNED_IN_HOME = "/overview"
MEDIA_TYPES = {
    ".js": "text/javascript",
    ".mjs": "text/javascript",
    ".css": "text/css",
    ".html": "text/html",
    ".json": "application/json",
    ".map": "application/json",
    ".svg": "image/svg+xml",
    ".png": "image/png",
}
# Revalidate every time (the ETag makes that a cheap 304), so an edited page shows at once.
HEADERS = {
    "Cache-Control": "no-cache",
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "same-origin",
}


def _not_found(what: str) -> HTTPException:
    return HTTPException(404, detail=[{"type": "not_found", "loc": ["path"], "msg": what}])


def _file(root: Path, relative: str) -> FileResponse:
    """A file inside `root`, never outside it (no `..`, no links out)."""
    root = root.resolve()
    path = (root / relative).resolve()
    if root not in path.parents or not path.is_file():
        raise _not_found(f"no file {relative}")
    media = MEDIA_TYPES.get(path.suffix.lower(), "application/octet-stream")
    return FileResponse(path, media_type=media, headers=HEADERS)


def _packages(web_dir: Path) -> frozenset[str]:
    try:
        manifest = json.loads((web_dir / "package.json").read_text())
    except (OSError, ValueError):
        return frozenset()
    return frozenset(manifest.get("dependencies", {}))


def install(app: FastAPI, web_dir: Path = WEB_DIR) -> None:
    packages = _packages(web_dir)

    def page(name: str) -> FileResponse:
        if not PAGE_NAME.match(name):
            raise _not_found(f"no page /{name}")
        return _file(web_dir, f"{name}.html")

    @app.get("/", include_in_schema=False, response_model=None)
    def index(request: Request) -> Response:
        """The sign-in page, or the overview for a browser that is signed in."""
        sid = request.cookies.get(SESSION_COOKIE)
        if sid and browser_session.lookup(request.app.state.db, sid) is not None:
            return RedirectResponse(SIGNED_IN_HOME, status_code=303)
        return page("index")

    @app.get("/lib/{package}/{path:path}", include_in_schema=False)
    async def library(package: str, path: str) -> FileResponse:
        if package not in packages:
            raise _not_found(f"no library {package}")
        folder, _, rest = path.partition("/")
        if folder not in LIBRARY_FOLDERS.get(package, ()) or not rest:
            raise _not_found(f"no file {path} of {package}")
        return _file(web_dir / "node_modules" / package / folder, rest)

    for folder in FOLDERS:

        def serve(path: str, folder: str = folder) -> FileResponse:
            return _file(web_dir / folder, path)

        app.add_api_route(
            f"/{folder}/{{path:path}}", serve, methods=["GET"], include_in_schema=False
        )

    @app.get("/{name}", include_in_schema=False)
    async def named_page(name: str) -> FileResponse:
        return page(name)
