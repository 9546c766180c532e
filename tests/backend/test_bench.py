"""The API benchmark's load phase against a slow stand-in server: its time limit counts the
timed requests only, and a phase with none gives no ratio instead of a ZeroDivisionError."""

from __future__ import annotations

import asyncio
import json

from backend import bench

SLOW_ANSWER_S = 0.05  # each answer of the stand-in server: 50 clients' warm-up takes 2.5 s


async def _slow_server() -> tuple[asyncio.AbstractServer, int]:
    body = json.dumps({"series": {"metric/0": {"step": [1, 2], "value": [0.0, 1.0]}}}).encode()

    async def answer(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            while await reader.readuntil(b"\r\n\r\n"):
                await asyncio.sleep(SLOW_ANSWER_S)
                writer.write(b"HTTP/1.1 200 OK\r\nContent-Length: %d\r\n\r\n" % len(body) + body)
                await writer.drain()
        except (asyncio.IncompleteReadError, ConnectionError):
            pass
        finally:
            writer.close()

    server = await asyncio.start_server(answer, bench.HOST, 0)
    return server, server.sockets[0].getsockname()[1]


def test_the_time_limit_starts_after_the_warm_up() -> None:
    async def go() -> tuple[list[float], float, int, int]:
        server, port = await _slow_server()
        async with server:
            # The warm-up (2 + 50 untimed requests, one after the other) outlasts the limit.
            return await bench._load(port, 1, clients=50, requests=500, max_s=0.5)

    latencies, wall_s, errors, points = asyncio.run(go())
    assert errors == 0 and points == 2
    # Every client got through at least its first timed request.
    assert len(latencies) >= 50
    assert wall_s < 5


def test_a_phase_with_no_timed_request_reports_none() -> None:
    main = bench._Phase(sorted([1.0, 2.0, 3.0]), 0.5, 0, 10, 0, [0.1])
    empty = bench._Phase([], 0.5, 0, 10, 0, [])
    out = bench._result(main, empty, clients=50, processes=2)
    assert out["rps"] == 6.0 and out["baseline_rps"] == 0.0
    assert out["rps_vs_baseline"] is None
    assert out["baseline_p50_ms"] is None and out["baseline_requests"] == 0
    json.dumps(out, allow_nan=False)  # valid JSON: no NaN percentiles


def test_a_client_reconnects_when_the_server_closed_its_idle_connection() -> None:
    async def go() -> list[int]:
        async def one_answer(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
            await reader.readuntil(b"\r\n\r\n")
            writer.write(b"HTTP/1.1 200 OK\r\nContent-Length: 2\r\n\r\nok")
            await writer.drain()
            writer.close()  # as uvicorn closes a keep-alive connection idle for 5 s

        server = await asyncio.start_server(one_answer, bench.HOST, 0)
        async with server:
            conn = bench._Conn(server.sockets[0].getsockname()[1])
            statuses = [(await conn.get("/api/health"))[0] for _ in range(3)]
            conn.close()
            return statuses

    assert asyncio.run(go()) == [200, 200, 200]
