"""Benchmark of the API on loopback: `python -m backend.bench`.

A server process (the real app under uvicorn, on a throwaway database in a temporary
folder) and this process as the load: `--clients` concurrent HTTP/1.1 keep-alive clients
alternate between listing runs (`GET /api/runs?limit=50`) and reading a run's 10 k metric
points (`GET /api/runs/{id}/metrics`), for a fixed number of requests (bounded in time too),
while a writer records a training update (10 metric points and the run's newest step, as a
worker does) every `--write-every-s`: each write changes both answers, so the server's
cached answers change all through the measurement. Then the SSE delay: metric points are
written the way a worker writes them, and the time until a subscribed client receives each
one is measured.

The last line printed is one JSON object: rps, p50_ms, p99_ms, sse_delay_s (the worst of
the samples), plus details.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import multiprocessing as mp
import os
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

TOKEN = "bench-token-0123456789abcdef"
HOST = "127.0.0.1"  # loopback only, always


def _serve(url: str, port: int, ready: Any) -> None:
    from backend.app import create_app
    from backend.server import Server
    from backend.settings import Settings

    app = create_app(Settings(db_url=url, admin_token=TOKEN, sse_poll_s=0.1))
    server = Server(app, host=HOST, port=port, log_level="error")
    parent = os.getppid()

    def watch() -> None:
        # Never outlive the benchmark, even if it was killed.
        while not server.should_exit:
            if os.getppid() != parent:
                server.stop()
            time.sleep(0.5)

    threading.Thread(target=watch, daemon=True).start()
    ready.set()
    server.run()


def _populate(url: str, runs: int, steps: int, names: int) -> int:
    """Runs to list, and one run with steps x names metric points; returns its id."""
    from sqlalchemy import insert

    from backend.crud import create_experiment, create_run
    from backend.schemas import RunIn
    from db import open_database
    from db.models import MetricPoint

    db = open_database(url)
    with db.write() as s:
        exp = create_experiment(s, "bench")
        ids = [create_run(s, exp.id, RunIn(name=f"run-{i:04d}"))[0].id for i in range(runs)]
        rows = [
            {"run_id": ids[0], "step": 512 * (k + 1), "name": f"metric/{j}", "value": k * 0.001 + j}
            for k in range(steps)
            for j in range(names)
        ]
        s.execute(insert(MetricPoint), rows)
    db.dispose()
    return ids[0]


class _Conn:
    """A minimal keep-alive HTTP/1.1 client: a load generator must cost far less than the
    server it loads (httpx spends more CPU parsing a 130 kB answer than the server spends
    making it, and both share this machine's two cores)."""

    def __init__(self, port: int) -> None:
        self.port = port
        self.reader: asyncio.StreamReader | None = None
        self.writer: asyncio.StreamWriter | None = None

    async def get(self, path: str) -> tuple[int, bytes]:
        if self.writer is None:
            self.reader, self.writer = await asyncio.open_connection(HOST, self.port)
        assert self.reader is not None
        self.writer.write(
            f"GET {path} HTTP/1.1\r\nHost: {HOST}\r\nAuthorization: Bearer {TOKEN}\r\n\r\n".encode()
        )
        head = await self.reader.readuntil(b"\r\n\r\n")
        lines = head.decode("latin-1").split("\r\n")
        status = int(lines[0].split()[1])
        length = 0
        for line in lines[1:]:
            name, _, value = line.partition(":")
            if name.lower() == "content-length":
                length = int(value)
        body = await self.reader.readexactly(length)
        return status, body

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()


class _Writer:
    """A training's metric writes, in a thread, every `period_s` until stopped."""

    def __init__(self, url: str, run_id: int, names: int, period_s: float) -> None:
        self.url, self.run_id, self.names, self.period_s = url, run_id, names, period_s
        self.writes = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="bench-writer", daemon=True)

    def _loop(self) -> None:
        from db import metrics, open_database

        db = open_database(self.url, migrate=False)
        step = 10**8
        while not self._stop.wait(self.period_s):
            step += 512
            with db.write() as s:
                values = {f"metric/{j}": step * 1e-6 + j for j in range(self.names)}
                metrics.record(s, self.run_id, step, values)
            self.writes += 1
        db.dispose()

    def __enter__(self) -> _Writer:
        if self.period_s > 0:
            self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(10)


async def _load(
    port: int, run_id: int, clients: int, requests: int, max_s: float
) -> tuple[list[float], float, int, int]:
    latencies: list[float] = []
    errors = 0
    remaining = requests
    deadline = time.perf_counter() + max_s
    paths = ["/api/runs?limit=50", f"/api/runs/{run_id}/metrics"]

    warm = _Conn(port)
    for path in paths:
        status, body = await warm.get(path)
        if status != 200:
            raise RuntimeError(f"{path} answered {status}: {body[:200]!r}")
    data = json.loads(body)
    points = sum(len(v["step"]) for v in data["series"].values())
    warm.close()

    async def one_client(k: int) -> None:
        nonlocal remaining, errors
        conn = _Conn(port)
        i = k
        try:
            while remaining > 0 and time.perf_counter() < deadline:
                remaining -= 1
                t0 = time.perf_counter()
                status, _ = await conn.get(paths[i % 2])
                latencies.append(time.perf_counter() - t0)
                errors += status != 200
                i += 1
        finally:
            conn.close()

    t0 = time.perf_counter()
    await asyncio.gather(*(one_client(k) for k in range(clients)))
    return latencies, time.perf_counter() - t0, errors, points


def _sse_delays(base: str, url: str, run_id: int, samples: int) -> list[float]:
    """Write a metric point as a worker does; time until the subscriber sees it."""
    import httpx

    from backend.sse_client import read_events
    from db import metrics, open_database

    db = open_database(url, migrate=False)
    sent: dict[int, float] = {}
    delays: list[float] = []
    ready = threading.Event()

    def listen() -> None:
        q = f"{base}/api/events?run_id={run_id}&topic=metrics&token={TOKEN}&duration_s=120"
        with httpx.stream("GET", q, timeout=30) as r:
            for ev in read_events(r):
                if ev.event == "hello":
                    ready.set()
                    continue
                step = int(ev.data["step"])
                if step in sent:
                    delays.append(time.perf_counter() - sent[step])
                if len(delays) >= samples:
                    return

    t = threading.Thread(target=listen, daemon=True)
    t.start()
    if not ready.wait(30):
        raise RuntimeError("the SSE stream did not open")
    for k in range(samples):
        step = 10**9 + k
        with db.write() as s:
            metrics.record(s, run_id, step, {"bench/sse": float(k)})
            sent[step] = time.perf_counter()  # just before the commit: a slight overestimate
        time.sleep(0.137)  # off the server's poll period, so delays sample its whole phase
    t.join(30)
    db.dispose()
    return delays


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m backend.bench", description=__doc__)
    p.add_argument("--clients", type=int, default=50)
    p.add_argument("--requests", type=int, default=3000)
    p.add_argument("--max-seconds", type=float, default=60.0)
    p.add_argument("--runs", type=int, default=200)
    p.add_argument("--metric-steps", type=int, default=1000)
    p.add_argument("--metric-names", type=int, default=10)
    p.add_argument("--sse-samples", type=int, default=20)
    p.add_argument(
        "--write-every-s",
        type=float,
        default=0.25,
        help="a training update written this often during the load (0: none)",
    )
    args = p.parse_args(argv)

    from backend.server import free_port

    with tempfile.TemporaryDirectory(prefix="drivelab-bench-") as tmp:
        url = f"sqlite:///{Path(tmp) / 'bench.db'}"
        run_id = _populate(url, args.runs, args.metric_steps, args.metric_names)
        port = free_port(HOST)
        ctx = mp.get_context("spawn")
        ready = ctx.Event()
        server = ctx.Process(target=_serve, args=(url, port, ready), daemon=True)
        server.start()
        try:
            base = f"http://{HOST}:{port}"
            _wait_up(base, ready)
            with _Writer(url, run_id, args.metric_names, args.write_every_s) as writer:
                lat, wall, errors, points = asyncio.run(
                    _load(port, run_id, args.clients, args.requests, args.max_seconds)
                )
            delays = _sse_delays(base, url, run_id, args.sse_samples)
        finally:
            server.terminate()
            server.join(15)
            if server.is_alive():
                server.kill()
    lat_ms = sorted(x * 1000 for x in lat)
    result = {
        "rps": round(len(lat) / wall, 1),
        "p50_ms": round(_pct(lat_ms, 50), 2),
        "p99_ms": round(_pct(lat_ms, 99), 2),
        "sse_delay_s": round(max(delays), 4) if delays else None,
        "sse_delay_median_s": round(statistics.median(delays), 4) if delays else None,
        "requests": len(lat),
        "errors": errors,
        "clients": args.clients,
        "metric_points_per_read": points,
        "writes_during_load": writer.writes,
        "mix": "GET /api/runs?limit=50 | GET /api/runs/{id}/metrics, alternating",
    }
    print(
        f"{len(lat)} requests in {wall:.1f} s by {args.clients} clients; "
        f"{points} metric points per read; {writer.writes} training updates written meanwhile; "
        f"{len(delays)} SSE samples",
        file=sys.stderr,
    )
    print(json.dumps(result))
    return 0 if errors == 0 and delays else 1


def _wait_up(base: str, ready: Any) -> None:
    import httpx

    if not ready.wait(60):
        raise RuntimeError("the server process did not start")
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            if httpx.get(f"{base}/api/health", timeout=1).status_code == 200:
                return
        except httpx.HTTPError:
            time.sleep(0.1)
    raise RuntimeError("the server did not answer /api/health")


def _pct(sorted_values: list[float], q: float) -> float:
    if not sorted_values:
        return float("nan")
    k = min(len(sorted_values) - 1, max(0, round(q / 100 * (len(sorted_values) - 1))))
    return sorted_values[k]


if __name__ == "__main__":
    sys.exit(main())
