"""`drivelab bench chart` (`python -m backend.chart_bench`): the dashboard's charts, measured
in Chromium against a real `drivelab serve` on a temporary database.

1. /bench-chart draws 10 series x 10,000 points and appends live points, each drawn at once
   (three variants: every point, decimated with full redraws, and the dashboard's way); the
   page times itself with performance.now(), until the pixels are on the canvas (a 1-pixel
   read-back after each draw).
2. Update latency: a run page is open; this process writes one training update at a time
   into the database (as a worker does) and the page notes when the new point is drawn.
   Latency = the page's clock at the draw minus this process's clock at the commit (one
   machine, one clock).
"""

from __future__ import annotations

import argparse
import json
import os
import secrets
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

CHROMIUM = os.environ.get("DRIVELAB_CHROMIUM", "/usr/bin/chromium")
ARGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-first-run"]
REPO = Path(__file__).resolve().parents[1]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _serve(home: Path, port: int, token: str) -> subprocess.Popen[bytes]:
    env = {**os.environ, "DRIVELAB_HOME": str(home), "DRIVELAB_ADMIN_TOKEN": token}
    env.pop("DRIVELAB_DB_URL", None)
    cmd = [sys.executable, "-m", "workers.cli.main", "serve", "--port", str(port)]
    cmd += ["--workers", "0", "--api-processes", "1", "--no-seed", "--scene-port", "0"]
    cmd += ["--db", f"sqlite:///{home / 'drivelab.db'}"]
    proc = subprocess.Popen(
        cmd, cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT
    )
    for _ in range(600):
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/health", timeout=2):
                return proc
        except OSError:
            time.sleep(0.2)
    proc.kill()
    raise SystemExit("drivelab serve did not start")


def _make_run(url: str) -> int:
    from db import open_database
    from db.models import Experiment, Run

    db = open_database(url, migrate=False)
    with db.write() as s:
        exp = Experiment(name="chart-bench", description="made by drivelab bench chart")
        s.add(exp)
        s.flush()
        run = Run(experiment_id=exp.id, name="latency", config={"total_steps": 10**9}, seed=0,
                  status="running", gp_fit_id=None, last_step=0)  # fmt: skip
        s.add(run)
        s.flush()
        return int(run.id)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--updates", type=int, default=30, help="training updates written (default 30)")
    p.add_argument("--interval-s", type=float, default=0.5, help="time between updates")
    args = p.parse_args(argv)

    from playwright.sync_api import sync_playwright

    from db import open_database
    from db.metrics import record

    home = Path(tempfile.mkdtemp(prefix="drivelab-chart-bench-"))
    port, token = _free_port(), secrets.token_urlsafe(24)
    db_url = f"sqlite:///{home / 'drivelab.db'}"
    server = _serve(home, port, token)
    try:
        run_id = _make_run(db_url)
        db = open_database(db_url, migrate=False)
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            context = browser.new_context(base_url=f"http://127.0.0.1:{port}")
            context.request.post("/api/session", data={"token": token})
            page = context.new_page()
            # The page measures while it loads (three variants, a minute on a loaded machine):
            # wait for its result, not for its load event.
            page.goto("/bench-chart", wait_until="commit")
            page.wait_for_function("() => window.__benchResult", timeout=240_000)
            chart = page.evaluate("() => window.__benchResult")

            page.goto(f"/run?id={run_id}")
            page.wait_for_selector("body[data-ready]", timeout=60_000)
            # The page notes, on each frame, when the SPS chart holds a new step.
            page.evaluate(
                """() => { window.__seen = {}; const tick = () => {
                    const c = window.__drivelab.charts.get('charts/SPS')?.chart;
                    const u = c?.uplot;
                    if (u && u.data[0].length) {
                        const step = u.data[0][u.data[0].length - 1];
                        if (!(step in window.__seen)) window.__seen[step] = Date.now();
                    }
                    requestAnimationFrame(tick); }; tick(); }"""
            )
            written: dict[int, float] = {}
            for i in range(1, args.updates + 1):
                step = i * 1000
                with db.write() as s:
                    record(s, run_id, step, {"charts/SPS": 1000.0 + i, "charts/episodic_return": i})
                written[step] = time.time() * 1000
                time.sleep(args.interval_s)
            time.sleep(2)
            seen = page.evaluate("() => window.__seen")
            browser.close()
        lat = [seen[str(k)] - v for k, v in written.items() if str(k) in seen]
        out = {
            "chart": chart,
            "update_latency_ms": {
                "n": len(lat),
                "missed": len(written) - len(lat),
                "median": statistics.median(lat) if lat else None,
                "p95": sorted(lat)[int(len(lat) * 0.95)] if lat else None,
                "max": max(lat) if lat else None,
            },
        }
        print(json.dumps(out, indent=2))
    finally:
        server.terminate()
        server.wait(timeout=30)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
