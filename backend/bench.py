"""Benchmark of the API on loopback: `python -m backend.bench`.

The API as `drivelab serve` runs it (the real app under uvicorn in `--api-processes`
processes on one socket, on a throwaway database in a temporary folder) and this process as
the load: `--clients` concurrent HTTP/1.1 keep-alive clients
alternate between listing runs (`GET /api/runs?limit=50`) and reading a run's 10 k metric
points (`GET /api/runs/{id}/metrics`), for a fixed number of requests (bounded in time too),
while a writer records a training update (10 metric points and the run's newest step, as a
worker does) every `--write-every-s`: each write changes both answers, so the server's
cached answers change all through the measurement. Then the SSE delay: metric points are
written the way a worker writes them, and the time until a subscribed client receives each
one is measured.

A baseline follows (unless `--no-baseline`): the same server and load with the response
cache off, so every request reads and encodes its answer; `rps_vs_baseline` is the ratio.
Last, the parts of the hot read timed alone: the revision lookup against the session and
count that validated answers before, and appending a training update to a cached answer
against encoding the whole series.

The last line printed is one JSON object: rps, p50_ms, p99_ms, sse_delay_s (the worst of
the samples), the baseline's figures and details.
"""

from __future__ import annotations

import argparse
import asyncio
import gc
import json
import multiprocessing as mp
import statistics
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

TOKEN = "bench-token-0123456789abcdef"
HOST = "127.0.0.1"  # loopback only, always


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
        reused = self.writer is not None
        try:
            return await self._get(path)
        except (asyncio.IncompleteReadError, ConnectionError):
            if not reused:
                raise
            # The server closed the idle keep-alive connection (uvicorn does after 5 s; a
            # loaded server's warm-up of 50 clients can take longer): reconnect, once, as
            # an HTTP client does.
            self.close()
            self.writer = None
            return await self._get(path)

    async def _get(self, path: str) -> tuple[int, bytes]:
        if self.writer is None:
            self.reader, self.writer = await asyncio.open_connection(HOST, self.port)
        assert self.reader is not None and self.writer is not None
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


def _update(step: int, names: int) -> dict[str, float]:
    """One training update's scalars, as the populated run has them."""
    return {f"metric/{j}": step * 1e-6 + j for j in range(names)}


def _write_loop(
    url: str, run_id: int, names: int, period_s: float, first_step: int, stop: Any, count: Any
) -> None:
    from db import metrics, open_database

    db = open_database(url, migrate=False)
    step = first_step
    while not stop.wait(period_s):
        step += 512
        with db.write() as s:
            metrics.record(s, run_id, step, _update(step, names))
        count.value += 1
    db.dispose()


class _Writer:
    """A training's metric writes every `period_s` until stopped, from a process of its own
    as a worker's are (in this one, its GIL time would stall the load and inflate latency)."""

    def __init__(self, url: str, run_id: int, names: int, period_s: float, first_step: int):
        ctx = mp.get_context("spawn")
        self.period_s = period_s
        self._stop = ctx.Event()
        self._count = ctx.Value("i", 0)
        self._proc = ctx.Process(
            target=_write_loop,
            args=(url, run_id, names, period_s, first_step, self._stop, self._count),
            daemon=True,
        )

    @property
    def writes(self) -> int:
        return int(self._count.value)

    def __enter__(self) -> _Writer:
        if self.period_s > 0:
            self._proc.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        if self._proc.pid is not None:  # started
            self._proc.join(30)


async def _load(
    port: int, run_id: int, clients: int, requests: int, max_s: float
) -> tuple[list[float], float, int, int]:
    latencies: list[float] = []
    errors = 0
    remaining = requests
    paths = ["/api/runs?limit=50", f"/api/runs/{run_id}/metrics"]

    warm = _Conn(port)
    for path in paths:
        status, body = await warm.get(path)
        if status != 200:
            raise RuntimeError(f"{path} answered {status}: {body[:200]!r}")
    data = json.loads(body)
    points = sum(len(v["step"]) for v in data["series"].values())
    warm.close()

    # Every client connects and makes one untimed request first, then all start together:
    # 50 connections opened at once are a start-up cost, not the steady latency measured.
    # (It also fills each API process's cache: a connection stays with the process that
    # accepted it.)
    conns = [_Conn(port) for _ in range(clients)]
    for k, conn in enumerate(conns):
        await conn.get(paths[k % 2])
    start = asyncio.Event()
    # The time limit starts with the timed requests: counted from before the warm-up, a
    # slow server (the baseline's, with no cache) could spend it all on untimed requests.
    deadline = float("inf")

    async def one_client(k: int) -> None:
        nonlocal remaining, errors
        conn = conns[k]
        i = k
        await start.wait()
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

    tasks = [asyncio.ensure_future(one_client(k)) for k in range(clients)]
    await asyncio.sleep(0)
    t0 = time.perf_counter()
    deadline = t0 + max_s
    start.set()
    await asyncio.gather(*tasks)
    return latencies, time.perf_counter() - t0, errors, points


def _run_loop(coro: Any) -> Any:
    """The load on uvloop when it is installed (it is with the service's dependencies): the
    load generator shares the machine with the server, so the less it costs the better."""
    try:
        import uvloop
    except ImportError:
        return asyncio.run(coro)
    return uvloop.run(coro)


def _sse_delays(base: str, url: str, run_id: int, samples: int) -> list[float]:
    """Write a metric point as a worker does; time until the subscriber sees it."""
    import httpx
    from httpx_sse import EventSource

    from db import metrics, open_database

    db = open_database(url, migrate=False)
    sent: dict[int, float] = {}
    delays: list[float] = []
    ready = threading.Event()

    def listen() -> None:
        q = f"{base}/api/events?run_id={run_id}&topic=metrics&token={TOKEN}&duration_s=120"
        with httpx.stream("GET", q, timeout=30) as r:
            for ev in EventSource(r).iter_sse():
                if ev.event == "hello":
                    ready.set()
                    continue
                step = int(ev.json()["step"])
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


def _median_s(fn: Any, n: int) -> float:
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _parts(url: str, run_id: int, names: int) -> dict[str, float]:
    """The pieces of the hot read, each timed alone (medians), against what they replace."""
    from sqlalchemy import func, select

    from backend import metrics_read
    from db import metrics, open_database, revisions
    from db.models import MetricPoint, Run

    db = open_database(url, migrate=False)
    key: metrics_read.Key = (run_id, -1, (), 100_000)

    def old_validator() -> None:  # what a request paid before the counters: a session + count
        with db.read() as s:
            s.get(Run, run_id)
            s.execute(
                select(func.count(), func.max(MetricPoint.step)).where(
                    MetricPoint.run_id == run_id, MetricPoint.step > -1
                )
            ).one()

    lookup = _median_s(lambda: metrics_read.run_revision(db, run_id), 2000)
    counted = _median_s(old_validator, 200)
    entry = metrics_read.build(db, key)
    appends, encodes = [], []
    step = entry.last_step or 0  # after everything the load and the SSE samples wrote
    for _ in range(20):
        step += 512
        with db.write() as s:
            metrics.record(s, run_id, step, _update(step, names))
        t0 = time.perf_counter()
        extended = metrics_read.extend(db, key, entry)
        appends.append(time.perf_counter() - t0)
        if extended is None or extended.version != revisions.current(db, revisions.metrics(run_id)):
            raise RuntimeError("appending a training update did not extend the cached answer")
        entry = extended
        t0 = time.perf_counter()
        metrics_read.build(db, key)
        encodes.append(time.perf_counter() - t0)
    db.dispose()
    append, encode = statistics.median(appends), statistics.median(encodes)
    return {
        "revision_lookup_us": round(lookup * 1e6, 1),
        "count_validator_us": round(counted * 1e6, 1),
        "lookup_vs_count": round(counted / lookup, 1),
        "metric_append_ms": round(append * 1e3, 3),
        "metric_encode_ms": round(encode * 1e3, 2),
        "append_vs_encode": round(encode / append, 1),
    }


@dataclass
class _Phase:
    latencies_ms: list[float]
    wall_s: float
    errors: int
    points: int
    writes: int
    sse_delays: list[float]

    @property
    def rps(self) -> float:
        return len(self.latencies_ms) / self.wall_s if self.wall_s > 0 else 0.0

    def pct(self, q: float) -> float | None:
        return _pct(self.latencies_ms, q)


def _phase(
    url: str, run_id: int, args: argparse.Namespace, cache_entries: int, sse: bool, first_step: int
) -> _Phase:
    """The API as `drivelab serve` runs it (its processes on one socket), the load with the
    writer beside it, then (if asked) the SSE delay."""
    from backend.server import APIProcesses, free_port
    from backend.settings import Settings

    port = free_port(HOST)
    settings = Settings(
        db_url=url, admin_token=TOKEN, sse_poll_s=0.1, response_cache_entries=cache_entries
    )
    server = APIProcesses(settings, HOST, port, args.api_processes)
    server.start()
    try:
        base = f"http://{HOST}:{port}"
        _wait_up(base)
        writer = _Writer(url, run_id, args.metric_names, args.write_every_s, first_step)
        gc.collect()
        gc.freeze()  # the load generator's own collector pauses are not the server's latency
        with writer:
            lat, wall, errors, points = _run_loop(
                _load(port, run_id, args.clients, args.requests, args.max_seconds)
            )
        delays = _sse_delays(base, url, run_id, args.sse_samples) if sse else []
    finally:
        server.stop()
    return _Phase(sorted(x * 1000 for x in lat), wall, errors, points, writer.writes, delays)


def main(argv: list[str] | None = None) -> int:
    from workers.cli.serve import DEFAULT_API_PROCESSES

    p = argparse.ArgumentParser(prog="python -m backend.bench", description=__doc__)
    p.add_argument("--clients", type=int, default=50)
    p.add_argument("--requests", type=int, default=20000)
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
    p.add_argument("--baseline-requests", type=int, default=500)
    p.add_argument(
        "--api-processes",
        type=int,
        default=DEFAULT_API_PROCESSES,
        help="processes serving the API, as `drivelab serve --api-processes` "
        f"(default {DEFAULT_API_PROCESSES}, as there)",
    )
    p.add_argument(
        "--no-baseline",
        action="store_true",
        help="skip the baseline: the same server and load with the response cache off",
    )
    p.add_argument(
        "--db",
        metavar="URL",
        help="an EMPTY database to run on (e.g. postgresql+psycopg://user@host/db); "
        "default: an SQLite file in a temporary folder",
    )
    args = p.parse_args(argv)

    with tempfile.TemporaryDirectory(prefix="drivelab-bench-") as tmp:
        url = args.db or f"sqlite:///{Path(tmp) / 'bench.db'}"
        run_id = _populate(url, args.runs, args.metric_steps, args.metric_names)
        main_ = _phase(url, run_id, args, cache_entries=256, sse=True, first_step=10**8)
        base = None
        if not args.no_baseline:
            args.requests = args.baseline_requests
            base = _phase(url, run_id, args, cache_entries=0, sse=False, first_step=2 * 10**8)
        parts = _parts(url, run_id, args.metric_names)
    result = _result(main_, base, args.clients, args.api_processes)
    delays = main_.sse_delays
    print(
        f"{len(main_.latencies_ms)} requests in {main_.wall_s:.1f} s by {args.clients} clients; "
        f"{main_.points} metric points per read; {main_.writes} training updates written "
        f"meanwhile; {len(delays)} SSE samples",
        file=sys.stderr,
    )
    if base is not None:
        print(
            f"baseline (response cache off): {base.rps:.0f} rps, p50 {_ms(base.pct(50))} ms, "
            f"p99 {_ms(base.pct(99))} ms; with the cache {result['rps_vs_baseline']}x the rps",
            file=sys.stderr,
        )
    result |= parts
    print(
        f"revision lookup {parts['revision_lookup_us']} µs vs the old session + count "
        f"{parts['count_validator_us']} µs ({parts['lookup_vs_count']}x); appending an update "
        f"{parts['metric_append_ms']} ms vs encoding the series {parts['metric_encode_ms']} ms "
        f"({parts['append_vs_encode']}x)",
        file=sys.stderr,
    )
    print(json.dumps(result))
    errors = main_.errors + (base.errors if base is not None else 0)
    timed = bool(main_.latencies_ms) and (base is None or bool(base.latencies_ms))
    if not timed:
        print("no timed request finished within --max-seconds: raise it", file=sys.stderr)
    return 0 if errors == 0 and delays and timed else 1


def _round(value: float | None, digits: int) -> float | None:
    return None if value is None else round(value, digits)


def _ms(value: float | None) -> str:
    return "-" if value is None else f"{value:.0f}"


def _result(main_: _Phase, base: _Phase | None, clients: int, processes: int) -> dict[str, Any]:
    """The JSON figures of the load phases. A phase with no timed request (its time limit
    too short for the server) has no percentiles and no ratio: None, not a crash."""
    delays = main_.sse_delays
    result: dict[str, Any] = {
        "rps": round(main_.rps, 1),
        "p50_ms": _round(main_.pct(50), 2),
        "p99_ms": _round(main_.pct(99), 2),
        "sse_delay_s": round(max(delays), 4) if delays else None,
        "sse_delay_median_s": round(statistics.median(delays), 4) if delays else None,
        "requests": len(main_.latencies_ms),
        "errors": main_.errors,
        "clients": clients,
        "api_processes": processes,
        "metric_points_per_read": main_.points,
        "writes_during_load": main_.writes,
        "mix": "GET /api/runs?limit=50 | GET /api/runs/{id}/metrics, alternating",
    }
    if base is not None:
        result |= {
            "baseline_rps": round(base.rps, 1),
            "baseline_p50_ms": _round(base.pct(50), 2),
            "baseline_p99_ms": _round(base.pct(99), 2),
            "baseline_requests": len(base.latencies_ms),
            "rps_vs_baseline": round(main_.rps / base.rps, 2) if base.rps > 0 else None,
            "baseline": "the same server and load with the response cache off",
        }
    return result


def _wait_up(base: str) -> None:
    import httpx

    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            if httpx.get(f"{base}/api/health", timeout=1).status_code == 200:
                return
        except httpx.HTTPError:
            time.sleep(0.1)
    raise RuntimeError("the server did not answer /api/health")


def _pct(sorted_values: list[float], q: float) -> float | None:
    if not sorted_values:
        return None
    k = min(len(sorted_values) - 1, max(0, round(q / 100 * (len(sorted_values) - 1))))
    return sorted_values[k]


if __name__ == "__main__":
    sys.exit(main())
