"""Benchmark of the drive page on loopback: `drivelab bench drive` (or `python -m` this module).

1. In headless Chromium (software WebGL), a person's session on the drive page: the time from
   a key press to the end of the frame callback that drew the first state the server computed
   with the new controls (`window.driveStats.latencies_ms`), and to the start of the frame
   after it, when the browser had taken that frame (`shown_latencies_ms`); the frame rate.
2. N sessions at once over WebSockets (Python clients holding the right lane), served by ONE
   API process: that process's CPU time per session, and how late the 10 Hz ticks ran
   (`late_ms` of every state; a tick later than one period is a missed deadline).

Prints one JSON report (and writes it with --out); the machine's load average is in it,
because the figures are only as quiet as the machine was.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import secrets
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[2]
CHROMIUM = os.environ.get("DRIVELAB_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]
TICK_S = 0.1


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class Service:
    """`drivelab serve` with one API process, no workers, no 3D view, on a temp database."""

    def __init__(self) -> None:
        self.home = Path(tempfile.mkdtemp(prefix="drivelab-bench-drive-"))
        self.port = _free_port()
        self.token = secrets.token_urlsafe(24)
        self.url = f"http://127.0.0.1:{self.port}"
        env = {**os.environ, "DRIVELAB_HOME": str(self.home), "DRIVELAB_ADMIN_TOKEN": self.token}
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "workers.cli.main",
                "serve",
                "--port",
                str(self.port),
                "--workers",
                "0",
                "--api-processes",
                "1",
                "--no-seed",
                "--scene-port",
                "0",
                "--db",
                f"sqlite:///{self.home / 'drivelab.db'}",
            ],
            cwd=REPO,
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            try:
                with urllib.request.urlopen(f"{self.url}/api/health", timeout=2):
                    return
            except OSError:
                time.sleep(0.3)
        self.stop()
        raise RuntimeError("drivelab serve did not start")

    def stop(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(20)
        except subprocess.TimeoutExpired:
            self.proc.kill()


# The floor of this browser on this machine: one spinning cube, same window, same WebGL.
CUBE_PAGE = """<!doctype html><html><head><script type="importmap">
{"imports": {"three": "/lib/three/build/three.module.js"}}</script></head>
<body style="margin:0"><canvas id="c" style="width:100vw;height:100vh;display:block"></canvas>
<script type="module">
import * as THREE from "three";
const c = document.getElementById("c");
const r = new THREE.WebGLRenderer({ canvas: c });
r.setSize(c.clientWidth, c.clientHeight, false);
const s = new THREE.Scene();
const cam = new THREE.PerspectiveCamera(60, c.clientWidth / c.clientHeight, 0.1, 100);
cam.position.z = 3;
const m = new THREE.Mesh(new THREE.BoxGeometry(1, 1, 1), new THREE.MeshNormalMaterial());
s.add(m);
let n = 0; const t0 = performance.now();
function loop() { m.rotation.y += 0.02; r.render(s, cam); n++;
  if (performance.now() - t0 < 4000) requestAnimationFrame(loop); else window.fps = n / 4; }
requestAnimationFrame(loop);
</script></body></html>"""


def cube_fps(ctx: Any) -> float:
    page = ctx.new_page()
    page.goto("/api/health")  # the server's origin, so the page may load /lib/three
    page.set_content(CUBE_PAGE)
    page.wait_for_function("window.fps !== undefined", timeout=60_000)
    fps = float(page.evaluate("window.fps"))
    page.close()
    return round(fps, 1)


def browser_session(svc: Service, presses: int, width: int, height: int) -> dict[str, Any]:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
        ctx = b.new_context(base_url=svc.url, viewport={"width": width, "height": height})
        assert ctx.request.post("/api/session", data={"token": svc.token}).status == 200
        page = ctx.new_page()
        page.goto("/drive?track=paper&layout=none&practice_rounds=0&rounds=1")
        page.wait_for_selector("body[data-ready=true]")
        page.fill("#participant", "bench")
        page.click("#start")
        page.wait_for_selector("#go:visible", timeout=60_000)
        page.keyboard.press("Enter")
        page.wait_for_function("window.driveStats.states > 10", timeout=30_000)
        fps = []
        for k in range(presses):
            key = "ArrowLeft" if k % 2 == 0 else "ArrowRight"
            if page.is_visible("#go"):  # the round ended (off the road): drive it again
                page.keyboard.press("Enter")
                page.wait_for_timeout(500)
            # A press and its release, each measured once a frame shows its effect.
            for action in (page.keyboard.down, page.keyboard.up):
                seen = page.evaluate("window.driveStats.latencies_ms.length")
                action(key)
                with contextlib.suppress(Exception):  # the round ended first: not measured
                    page.wait_for_function(
                        f"window.driveStats.latencies_ms.length > {seen}", timeout=5_000
                    )
            page.wait_for_timeout(300)
            fps.append(page.evaluate("window.driveStats.fps"))
        stats = page.evaluate("window.driveStats")
        page.close()
        cube = cube_fps(ctx)
        b.close()
    lat = np.asarray(stats["latencies_ms"], dtype=float)
    shown = np.asarray(stats.get("shown_latencies_ms", []), dtype=float)
    return {
        "viewport": f"{width}x{height}",
        "key_events": 2 * presses,
        "latencies_measured": int(lat.size),
        "latency_ms_median": round(float(np.median(lat)), 1) if lat.size else None,
        "latency_ms_p90": round(float(np.percentile(lat, 90)), 1) if lat.size else None,
        "latency_ms_max": round(float(lat.max()), 1) if lat.size else None,
        "shown_latency_ms_median": round(float(np.median(shown)), 1) if shown.size else None,
        "shown_latency_ms_p90": round(float(np.percentile(shown, 90)), 1) if shown.size else None,
        "drawn_pixels": stats.get("pixels"),
        "fps_median": float(np.median(fps)) if fps else None,
        "fps_min": float(min(fps)) if fps else None,
        "reference_one_cube_fps": cube,
        "states": stats["states"],
    }


async def _client(url: str, token: str, k: int, stop_at: float, late: list[float]) -> int:
    import websockets

    rounds = 0
    async with websockets.connect(
        url, additional_headers={"Authorization": f"Bearer {token}"}
    ) as ws:
        start = {"type": "start", "participant": f"bench-{k}", "track": "paper",
                 "layout": "paper17", "practice_rounds": 0, "rounds": 20}  # fmt: skip
        await ws.send(json.dumps(start))
        assert json.loads(await ws.recv())["type"] == "ready"
        await ws.send(json.dumps({"type": "go"}))
        seq, prev_d = 0, 3.0
        while time.monotonic() < stop_at:
            msg = json.loads(await ws.recv())
            if msg["type"] == "state":
                late.append(float(msg["late_ms"]))
                d = float(msg["D"])
                # Hold the right lane: steer right (negative) when left of D = 3 m, damped.
                steer = float(np.clip(0.08 * (d - 3.0) + 0.8 * (d - prev_d), -0.3, 0.3))
                prev_d = d
                seq += 1
                await ws.send(json.dumps({"type": "controls", "steering": steer,
                                          "torque": 0.3, "seq": seq}))  # fmt: skip
            elif msg["type"] == "round_end":
                rounds += 1
                if msg.get("finished"):
                    break
                prev_d = 3.0
                await ws.send(json.dumps({"type": "go"}))
    return rounds


async def _sessions(svc: Service, n: int, seconds: float) -> dict[str, Any]:
    url = f"ws://127.0.0.1:{svc.port}/ws/drive"
    late: list[float] = []
    warm = time.monotonic() + 3.0
    stop_at = warm + seconds
    tasks = [asyncio.create_task(_client(url, svc.token, k, stop_at, late)) for k in range(n)]
    await asyncio.sleep(max(0.0, warm - time.monotonic()))
    late.clear()  # from here on: all sessions are running
    cpu0, t0 = _cpu_s(svc.proc.pid), time.monotonic()
    await asyncio.sleep(seconds)
    cpu1, t1 = _cpu_s(svc.proc.pid), time.monotonic()
    rounds = await asyncio.gather(*tasks)
    arr = np.asarray(late, dtype=float)
    expected = n * seconds / TICK_S
    return {
        "sessions": n,
        "seconds": round(t1 - t0, 1),
        "states": int(arr.size),
        "states_expected": int(expected),
        "server_cpu_core_share": round((cpu1 - cpu0) / (t1 - t0), 3),
        "server_cpu_ms_per_session_per_s": round(1000 * (cpu1 - cpu0) / (t1 - t0) / n, 1),
        "late_ms_median": round(float(np.median(arr)), 2) if arr.size else None,
        "late_ms_p99": round(float(np.percentile(arr, 99)), 2) if arr.size else None,
        "late_ms_max": round(float(arr.max()), 2) if arr.size else None,
        "missed_deadlines": int((arr > 1000 * TICK_S).sum()),
        "rounds_ended": int(sum(rounds)),
    }


def idle_cpu(svc: Service, seconds: float) -> float:
    cpu0, t0 = _cpu_s(svc.proc.pid), time.monotonic()
    time.sleep(seconds)
    return round((_cpu_s(svc.proc.pid) - cpu0) / (time.monotonic() - t0), 3)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sessions", type=int, default=20, help="sessions at once (default 20)")
    p.add_argument("--seconds", type=float, default=20.0, help="measuring window (default 20)")
    p.add_argument("--presses", type=int, default=10, help="key presses in the browser (x2)")
    p.add_argument("--viewport", default="1280x720", help="browser window (default 1280x720)")
    p.add_argument("--no-browser", action="store_true", help="only the sessions part")
    p.add_argument("--out", type=Path, default=None, help="also write the report here (JSON)")
    a = p.parse_args(argv)
    if a.sessions < 1 or a.seconds <= 0:
        p.error("--sessions must be 1 or more and --seconds positive")
    w, h = (int(v) for v in a.viewport.split("x"))
    report: dict[str, Any] = {"cpu_count": os.cpu_count(), "load_avg_start": os.getloadavg()}
    svc = Service()
    try:
        report["server_idle_cpu_core_share"] = idle_cpu(svc, 3.0)
        if not a.no_browser:
            report["browser"] = browser_session(svc, a.presses, w, h)
        report["many"] = asyncio.run(_sessions(svc, a.sessions, a.seconds))
    finally:
        svc.stop()
    report["load_avg_end"] = os.getloadavg()
    text = json.dumps(report, indent=2)
    print(text)
    if a.out:
        a.out.write_text(text + "\n")
    return report


if __name__ == "__main__":
    main()
