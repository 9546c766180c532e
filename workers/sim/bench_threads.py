"""The ray kernel's threads, alone and beside other work: env steps per second of the
batched env (16 cars) with the observation kernel on 1 and on all threads, first on an
otherwise idle machine, then beside `--busy` processes that each keep one core busy (as a
second training or the test suite does), all in one run.

    python -m workers.sim.bench_threads [--seconds 3] [--busy 1]

A threaded kernel step ends when its slowest thread ends: when another process holds a
core, that thread waits for the scheduler. The last line is one JSON object with the rates
and each ratio of 1 thread to all.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import time

import numba as nb

from workers.sim.bench import bench_batched
from workers.sim.observation import set_observation_threads

CARS = 16


def _burn(stop: mp.synchronize.Event) -> None:  # type: ignore[name-defined]
    x = 0
    while not stop.is_set():
        for _ in range(100_000):
            x += 1


def rate(threads: int, seconds: float) -> float:
    """Env steps per second of the batched env with `threads` kernel threads."""
    set_observation_threads(threads)
    return bench_batched(CARS, seconds)


def measure(seconds: float) -> dict[str, float]:
    """Rates with 1 and with all kernel threads, alternated twice (the better of each)."""
    every = nb.config.NUMBA_NUM_THREADS
    runs: dict[str, list[float]] = {"1": [], "all": []}
    for _ in range(2):
        runs["1"].append(rate(1, seconds / 2))
        runs["all"].append(rate(every, seconds / 2))
    one, many = max(runs["1"]), max(runs["all"])
    return {"one_thread": round(one, 1), "all_threads": round(many, 1),
            "ratio_one_to_all": round(one / many, 2)}  # fmt: skip


def main(argv: list[str] | None = None) -> dict[str, object]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="time per measurement")
    parser.add_argument("--busy", type=int, default=1, help="busy processes in the second part")
    args = parser.parse_args(argv)
    if args.busy < 1:
        parser.error("--busy must be 1 or more")
    threads = nb.config.NUMBA_NUM_THREADS
    idle = measure(args.seconds)
    stop = mp.get_context("spawn").Event()
    burners = [mp.get_context("spawn").Process(target=_burn, args=(stop,), daemon=True)
               for _ in range(args.busy)]  # fmt: skip
    for p in burners:
        p.start()
    try:
        time.sleep(0.5)  # the burners are running
        beside = measure(args.seconds)
    finally:
        stop.set()
        for p in burners:
            p.join(timeout=5)
    for name, row in (("idle", idle), (f"beside {args.busy} busy", beside)):
        print(
            f"{name:16s} 1 thread {row['one_thread']:8.0f}   {threads} threads "
            f"{row['all_threads']:8.0f} steps/s   1 / {threads}: {row['ratio_one_to_all']:.2f}"
        )
    result: dict[str, object] = {
        "cores": os.cpu_count(), "kernel_threads": threads, "idle": idle,
        "beside_busy": beside, "busy": args.busy,
    }  # fmt: skip
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
