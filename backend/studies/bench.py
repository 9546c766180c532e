"""Voting benchmark on loopback: `drivelab bench voting` (`python -m backend.studies.bench`).

Starts `drivelab serve` (no workers, no seed) on a temporary database holding one open study,
then N concurrent anonymous voters (asyncio tasks, each a browser of its own: its own httpx
client, cookie jar and keep-alive connection) run the voting page's loop for a bounded time:
next item, its clip, watching it for `--think-s` (10 s ± 50 % by default), the vote. A voter
who has judged every clip makes way for a new one.
Afterwards the votes in the database are counted: every acknowledged vote (a 200 that said
`stored`) must be there.

The study's clips are random bytes of a real clip's size (`--clip-bytes`): voting never reads
a clip's content, and building hundreds of real clips would need hundreds of drives. Every
voter comes from 127.0.0.1, so the per-address limits are off; the per-voter limit is off
too unless `--voter-limit` is given (then it measures the limit, not the server).

The last line printed is one JSON object (voters, votes_acknowledged, votes_stored,
votes_per_s, p99_ms, ...), written to --out as well when given.
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import gc
import hashlib
import importlib.util
import json
import os
import random
import secrets
import socket
import ssl
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[2]
START_TIMEOUT_S = 120.0
REAL_CLIP_BYTES = 52_224  # a 20 s clip of the paper track (payload_bytes of a built study)
# A voter watches a clip before answering: half of a default 20 s clip on average. Voters
# who never pause measure capacity, not a study's latency (200 of them always have 200
# requests queued, so their p99 is that queue): `--think-s 0`.
DEFAULT_THINK_S = 10.0
# A voter asks one thing at a time (next, its clip, the vote): one keep-alive connection.
VOTER_CONNECTIONS = 1
# gc's third threshold during the run: never reached, so no full collection.
NO_FULL_COLLECTION = 1_000_000_000


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def make_study(db_url: str, items: int, clip_bytes: int) -> str:
    """One open single-mode study of `items` clips (half marked human); returns its slug."""
    from backend.studies import crud
    from db import open_database
    from db.studies import StudyClip, StudyItem

    db = open_database(db_url)
    try:
        with db.write() as s:
            study = crud.create_study(
                s,
                {"name": "voting benchmark", "mode": "single", "n_clips": items},
            )
            study.build_status = "ready"
            study.status = "open"
            for k in range(items):
                raw = base64.b64encode(os.urandom(clip_bytes))[:clip_bytes]
                truth = "synthetic" if k % 2 else "agent"
                clip = StudyClip(
                    study_id=study.id,
                    public_id=secrets.token_urlsafe(12),
                    truth=truth,
                    agent="bench",
                    stretch=k % 8,
                    payload=raw,
                    etag=hashlib.sha256(raw).hexdigest()[:32],
                )
                s.add(clip)
                s.flush()
                s.add(
                    StudyItem(
                        study_id=study.id,
                        public_id=secrets.token_urlsafe(12),
                        clip_a_id=clip.id,
                        truth=truth,
                        agent="bench",
                        stretch=k % 8,
                    )
                )
            study.config = {"human_truths": ["synthetic"]}
            slug = study.slug
    finally:
        db.dispose()
    return slug


def start_server(home: Path, port: int, api_processes: int, env_extra: dict[str, str]) -> Any:
    env = {
        **os.environ,
        "DRIVELAB_HOME": str(home),
        "DRIVELAB_ADMIN_TOKEN": secrets.token_urlsafe(24),
        "PYTHONUNBUFFERED": "1",
        **env_extra,
    }
    env.pop("DRIVELAB_DB_URL", None)
    args = [
        sys.executable, "-m", "workers.cli.main", "serve", "--host", "127.0.0.1",
        "--port", str(port), "--workers", "0", "--api-processes", str(api_processes),
        "--no-seed", "--scene-port", "0", "--db", f"sqlite:///{home / 'drivelab.db'}",
    ]  # fmt: skip
    log = (home / "serve.log").open("wb")
    proc = subprocess.Popen(args, cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError((home / "serve.log").read_text(errors="replace"))
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/health", timeout=2):
                return proc
        except OSError:
            time.sleep(0.2)
    proc.kill()
    raise RuntimeError(f"drivelab serve did not answer in {START_TIMEOUT_S} s")


def percentile(values: list[float], q: float) -> float | None:
    if not values:
        return None
    v = sorted(values)
    return v[min(len(v) - 1, round(q / 100 * (len(v) - 1)))]


def _tree(root: int) -> dict[int, float]:
    """A process and its descendants: pid -> user + system CPU seconds (Linux /proc)."""
    tick = os.sysconf("SC_CLK_TCK")
    stats: dict[int, tuple[int, float]] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        stats[int(entry.name)] = (int(fields[1]), (int(fields[11]) + int(fields[12])) / tick)
    keep = {root}
    changed = True
    while changed:
        changed = False
        for pid, (ppid, _) in stats.items():
            if ppid in keep and pid not in keep:
                keep.add(pid)
                changed = True
    return {pid: stats.get(pid, (0, 0.0))[1] for pid in keep}


def tree_cpu_s(root: int) -> float:
    """User + system CPU seconds of a process and its children (Linux /proc)."""
    return sum(_tree(root).values())


def cpu_wait_s(pids: set[int] | list[int]) -> float:
    """Seconds the threads of these processes spent runnable but waiting for a CPU (the
    run-queue time of /proc/PID/task/TID/schedstat): what a process starved by other
    work "waits", as against one that sleeps on a lock or on I/O. Threads that ended
    before the call are not counted: a lower bound. 0 where /proc has no schedstat."""
    total_ns = 0
    for pid in pids:
        try:
            tasks = list(Path(f"/proc/{pid}/task").iterdir())
        except OSError:
            continue
        for task in tasks:
            try:
                total_ns += int((task / "schedstat").read_text().split()[1])
            except (OSError, IndexError, ValueError):
                continue
    return total_ns / 1e9


def _no_sniffio_search() -> None:
    """httpcore imports sniffio on every request and falls back to asyncio when it is not
    installed; the failed import searches all of sys.path each time, a tenth of this
    process's CPU with 200 voters. Marked absent, the import fails at once."""
    if importlib.util.find_spec("sniffio") is None:
        sys.modules.setdefault("sniffio", None)  # type: ignore[arg-type]


async def run_voters(base: str, voters: int, seconds: float, think_s: float) -> dict[str, Any]:
    _no_sniffio_search()
    import httpx

    deadline = 0.0  # set once the collector is prepared (below), just before the voters start
    lat: dict[str, list[float]] = {"vote": [], "next": [], "clip": []}
    acks = 0
    repeats = 0
    refused: dict[int, int] = {}
    errors = 0
    error_kinds: dict[str, int] = {}  # exception class -> count (a timeout, a closed socket)
    voter_count = 0

    rng = random.Random(0)
    # Each voter is a browser of its own: its own client, so its own cookie jar and its own
    # keep-alive connection. Not one client for all: httpcore's pool scans all its
    # connections for each one it checks on every request (quadratic in the pool), and with
    # 200 voters that scan took most of this process's core, so the latencies were the
    # voters' own queue (README, "Turing test", "Load"). What made 200 clients cost seconds
    # was loading the CA bundle for each; they share one SSL context instead (loopback is
    # plain HTTP anyway).
    tls = ssl.create_default_context()

    def browser() -> httpx.AsyncClient:
        return httpx.AsyncClient(
            base_url=base,
            timeout=30.0,
            verify=tls,
            limits=httpx.Limits(max_connections=VOTER_CONNECTIONS),
        )

    async def one_voter() -> None:
        nonlocal acks, repeats, errors, voter_count
        # Voters arrive spread over the first think time, not all in one instant.
        await asyncio.sleep(rng.uniform(0, think_s))
        while time.monotonic() < deadline:
            voter_count += 1
            # A newcomer is a new browser: an empty cookie jar.
            async with browser() as client:
                try:
                    r = await client.post("/api/start", json={})
                    if r.status_code != 200:
                        refused[r.status_code] = refused.get(r.status_code, 0) + 1
                        await asyncio.sleep(0.5)
                        continue
                    while time.monotonic() < deadline:
                        t0 = time.perf_counter()
                        r = await client.get("/api/next")
                        lat["next"].append(time.perf_counter() - t0)
                        nxt = r.json()
                        if not nxt["item"]:
                            break
                        t0 = time.perf_counter()
                        r = await client.get(f"/api/clips/{nxt['clips'][0]}")
                        lat["clip"].append(time.perf_counter() - t0)
                        if think_s:
                            # Watching the clip: a person takes this long (randomised).
                            await asyncio.sleep(think_s * rng.uniform(0.5, 1.5))
                        t0 = time.perf_counter()
                        r = await client.post(
                            "/api/votes", json={"item": nxt["item"], "answer": "person"}
                        )
                        lat["vote"].append(time.perf_counter() - t0)
                        if r.status_code == 200:
                            if r.json()["stored"]:
                                acks += 1
                            else:
                                repeats += 1
                        else:
                            refused[r.status_code] = refused.get(r.status_code, 0) + 1
                            retry = float(r.headers.get("retry-after", "1"))
                            left = max(0.0, deadline - time.monotonic())
                            await asyncio.sleep(min(retry, left))
                except httpx.HTTPError as exc:
                    errors += 1
                    kind = type(exc).__name__
                    error_kinds[kind] = error_kinds.get(kind, 0) + 1

    # This process measures the latencies, so its own pauses count in them: a full
    # collection stopped every voter for 90-240 ms, two to three times a minute (measured
    # with gc.callbacks, README "Turing test", "Load"), with the start-up's objects frozen
    # too. For the run (at most --seconds 600) only the young generations are collected:
    # they free what a request leaves behind.
    gc.collect()
    gc.freeze()
    thresholds = gc.get_threshold()
    gc.set_threshold(thresholds[0], thresholds[1], NO_FULL_COLLECTION)
    # The run's time starts now: a collection of a large heap (this process beside a test
    # suite) took longer than a short run's whole time, and no voter ever started.
    started = time.monotonic()
    deadline = started + seconds
    try:
        await asyncio.gather(*(one_voter() for _ in range(voters)))
    finally:
        gc.set_threshold(*thresholds)
        gc.unfreeze()
    wall = time.monotonic() - started
    ms = {k: [x * 1000 for x in v] for k, v in lat.items()}
    return {
        "wall_s": round(wall, 2),
        "acks": acks,
        "repeats": repeats,
        "refused": {str(k): v for k, v in sorted(refused.items())},
        "errors": errors,
        "error_kinds": dict(sorted(error_kinds.items())),
        "voter_sessions": voter_count,
        "latency_ms": {
            k: {
                "p50": _r(percentile(v, 50)),
                "p99": _r(percentile(v, 99)),
                "max": _r(max(v) if v else None),
            }
            for k, v in ms.items()
        },
    }


def _r(x: float | None) -> float | None:
    return None if x is None else round(x, 1)


def count_votes(db_url: str) -> int:
    from sqlalchemy import func, select

    from db import open_database
    from db.studies import StudyVote

    db = open_database(db_url)
    try:
        with db.read() as s:
            return int(s.scalar(select(func.count()).select_from(StudyVote)) or 0)
    finally:
        db.dispose()


def main(argv: list[str] | None = None) -> dict[str, Any]:
    p = argparse.ArgumentParser(prog="drivelab bench voting", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("--voters", type=int, default=200, help="concurrent voters (default 200)")
    p.add_argument("--seconds", type=float, default=60.0, help="voting time (default 60)")
    p.add_argument("--items", type=int, default=400, help="clips in the study (default 400)")
    p.add_argument("--clip-bytes", type=int, default=REAL_CLIP_BYTES, help="bytes per clip")
    p.add_argument("--api-processes", type=int, default=None, help="default: serve's default")
    p.add_argument(
        "--think-s",
        type=float,
        default=DEFAULT_THINK_S,
        help=f"seconds a voter watches a clip before voting, ±50 %% (default {DEFAULT_THINK_S:g}; "
        "0: as fast as possible, the server's capacity)",
    )
    p.add_argument(
        "--voter-limit", type=float, default=0.0, help="votes per voter per minute (0: off)"
    )
    p.add_argument("--out", type=Path, default=None, help="also write the JSON report here")
    args = p.parse_args(argv)
    if not (1 <= args.voters <= 2000 and 1 <= args.seconds <= 600 and 2 <= args.items <= 5000):
        p.error("--voters 1..2000, --seconds 1..600, --items 2..5000")
    if not 0 <= args.think_s <= args.seconds:
        p.error("--think-s: 0 (no pause) up to --seconds")
    from workers.cli.serve import DEFAULT_API_PROCESSES

    processes = args.api_processes or DEFAULT_API_PROCESSES
    with tempfile.TemporaryDirectory(prefix="drivelab-voting-") as tmp:
        home = Path(tmp)
        db_url = f"sqlite:///{home / 'drivelab.db'}"
        slug = make_study(db_url, args.items, args.clip_bytes)
        port = free_port()
        env = {
            "DRIVELAB_VOTE_PER_ADDRESS_PER_MIN": "0",
            "DRIVELAB_VOTERS_PER_ADDRESS_PER_MIN": "0",
            "DRIVELAB_VOTE_PER_VOTER_PER_MIN": str(args.voter_limit),
        }
        proc = start_server(home, port, processes, env)
        try:
            print(f"voting: {args.voters} voters for {args.seconds:g} s on :{port}",
                  file=sys.stderr)  # fmt: skip
            cpu0 = tree_cpu_s(proc.pid)
            server_pids = set(_tree(proc.pid))
            wait0 = cpu_wait_s(server_pids), cpu_wait_s([os.getpid()])
            client_cpu0, wall0 = time.process_time(), time.monotonic()
            run = asyncio.run(
                run_voters(
                    f"http://127.0.0.1:{port}/vote/{slug}", args.voters, args.seconds, args.think_s
                )
            )
            server_cpu_s = tree_cpu_s(proc.pid) - cpu0
            server_wait_s = cpu_wait_s(server_pids) - wait0[0]
            client_wait_s = cpu_wait_s([os.getpid()]) - wait0[1]
            # The voters' own CPU: one asyncio process playing 200 browsers can be the
            # bottleneck on a small machine; then the latencies are the client's queue.
            client_cpu_s = time.process_time() - client_cpu0
            window_s = time.monotonic() - wall0
        finally:
            proc.terminate()
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
        stored = count_votes(db_url)
    report = {
        "voters": args.voters,
        "seconds": args.seconds,
        "items": args.items,
        "clip_bytes": args.clip_bytes,
        "api_processes": processes,
        "voter_limit_per_min": args.voter_limit,
        "votes_acknowledged": run["acks"],
        "votes_stored": stored,
        "nothing_lost": stored >= run["acks"],
        "votes_per_s": round(run["acks"] / run["wall_s"], 1) if run["wall_s"] else None,
        "p99_ms": run["latency_ms"]["vote"]["p99"],
        "think_s": args.think_s,
        # Machine-independent-ish: the server's CPU per voting round (next + clip + vote).
        "server_cpu_ms_per_vote": round(1000 * server_cpu_s / max(1, run["acks"]), 2),
        # Cores used over the run: the server's processes, and the voters' (this process).
        "server_cpu_core_share": round(server_cpu_s / window_s, 3),
        "client_cpu_core_share": round(client_cpu_s / window_s, 3),
        # Seconds per second that threads were ready to run but waited for a CPU, summed
        # over threads (so it can pass the cores): large beside the cores used, the
        # processes were starved by other work on the machine rather than idle.
        "server_cpu_wait_core_share": round(server_wait_s / window_s, 3),
        "client_cpu_wait_core_share": round(client_wait_s / window_s, 3),
        **run,
        "load_average": [round(x, 2) for x in os.getloadavg()],
        "cpus": os.cpu_count(),
    }
    line = json.dumps(report)
    if args.out:
        args.out.write_text(line + "\n")
    print(line)
    return report


if __name__ == "__main__":
    main()
