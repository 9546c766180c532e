"""Simulator speed: env steps per second with the full 310-value state.

    python -m workers.sim.bench [--seconds 3]

Measures, in one run: one env on one core; the batched env with 16 and 64 cars on all
cores; and the straightforward reference (the same env with one pymunk segment query per
ray). Cars follow a cheap lane-keeping rule and restart at random places when an episode
ends. The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from workers.sim import BatchedDrivingEnv, DrivingEnv
from workers.sim.track import RIGHT_LANE_CENTER_M


def lane_keeping(d: np.ndarray, rel_heading: np.ndarray) -> np.ndarray:
    steer = np.clip(0.12 * (d - RIGHT_LANE_CENTER_M) - 2.0 * rel_heading, -1.0, 1.0)
    return np.stack([steer, np.full_like(steer, 0.25)], axis=-1)


def bench_single(seconds: float, sensor: str) -> float:
    env = DrivingEnv(sensor=sensor)
    _, info = env.reset(seed=0, options={"random_start": True})
    env.step(np.zeros(2))  # compile outside the timing
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        act = lane_keeping(np.array(info["D"]), np.array(info["rel_heading"]))
        _, _, term, trunc, info = env.step(act)
        steps += 1
        if term or trunc:
            _, info = env.reset(options={"random_start": True})
    return steps / (time.perf_counter() - t0)


def timed_rate(
    env: Any, n: int, seconds: float, per_step: Callable[[dict], float] | None = None
) -> tuple[float, float]:
    """Env steps per second of a vector env of `n` cars following the lane-keeping rule for
    `seconds` (its first step untimed), and the mean of `per_step(infos)` over the steps."""
    _, info = env.reset(seed=0, options={"random_start": True})
    env.step(np.zeros((n, 2)))
    steps, total, t0 = 0, 0.0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        _, _, _, _, info = env.step(lane_keeping(info["D"], info["rel_heading"]))
        total += per_step(info) if per_step is not None else 0.0
        steps += 1
    return steps * n / (time.perf_counter() - t0), total / max(steps, 1)


def bench_batched(n: int, seconds: float) -> float:
    env = BatchedDrivingEnv(n, autoreset_mode="same_step", autoreset_options={"random_start": True})
    return timed_rate(env, n, seconds)[0]


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="time per measurement")
    args = parser.parse_args(argv)
    cpus = sorted(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpus[0]})  # one env on one core
    single = bench_single(args.seconds, "analytic")
    reference = bench_single(args.seconds, "pymunk")
    os.sched_setaffinity(0, set(cpus))
    b16 = bench_batched(16, args.seconds)
    b64 = bench_batched(64, args.seconds)
    print(f"single env, 1 core       {single:10.0f} steps/s")
    print(f"reference (pymunk rays)  {reference:10.0f} steps/s")
    print(f"batched 16, {len(cpus)} cores     {b16:10.0f} steps/s")
    print(f"batched 64, {len(cpus)} cores     {b64:10.0f} steps/s")
    result = {
        "single_env_steps_per_s": round(single, 1),
        "batched16_steps_per_s": round(b16, 1),
        "batched64_steps_per_s": round(b64, 1),
        "reference_steps_per_s": round(reference, 1),
        "ratio_vs_reference": round(single / reference, 2),
    }
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
