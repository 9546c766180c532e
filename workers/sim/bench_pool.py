"""Pooled simulator speed against the size of the road pool: env steps per second of
`PooledDrivingEnv` with 16 cars whose roads are drawn from 1, 4, 16, 38 and 190 roads, and
of `BatchedDrivingEnv` (all 16 cars on one road, its ray kernel on one thread as in a
training) as the baseline, measured in one run, on one core.

    python -m workers.sim.bench_pool [--seconds 3] [--sizes 1,4,16,38,190]

A pooled car steps in its own road's core, so a step costs about one core step per road
that some car is on: the pool's size matters through how many distinct roads 16 cars hold.
Each measurement also reports that count (mean over the steps). Cars follow a cheap
lane-keeping rule, start at random places and draw a new road whenever an episode ends.
Every road's core is built before its timing starts. The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from workers.sim.bench import bench_batched, timed_rate
from workers.sim.observation import set_observation_threads
from workers.sim.pooled import PooledDrivingEnv, Road
from workers.sim.procedural import TRAIN_TRACKS

CARS = 16
LAYOUTS = ("alternating", "gaussian", "clusters")


def pool(size: int) -> list[Road]:
    """`size` roads: the paper's road first, then seeded layouts on `paper`, `gen314` and
    the procedural tracks, as a pooled training draws them."""
    tracks = ["paper", "gen314", *TRAIN_TRACKS]
    roads = [Road("paper", "paper17")]
    k = 0
    while len(roads) < size:
        track = tracks[k % len(tracks)]
        roads.append(Road(track, LAYOUTS[(k // len(tracks)) % len(LAYOUTS)], 1000 + k))
        k += 1
    return roads


def bench_pooled(size: int, seconds: float) -> tuple[float, float]:
    roads = pool(size)
    env = PooledDrivingEnv(CARS, roads, autoreset_mode="same_step",
                           autoreset_options={"random_start": True})  # fmt: skip
    for r in range(len(roads)):
        env.core_of(r)
    return timed_rate(env, CARS, seconds, lambda info: len(np.unique(info["road"])))


def main(argv: list[str] | None = None) -> dict[str, object]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="time per measurement")
    parser.add_argument("--sizes", default="1,4,16,38,190", help="pool sizes, comma-separated")
    args = parser.parse_args(argv)
    try:
        sizes = [int(x) for x in args.sizes.split(",")]
    except ValueError:
        parser.error(f"--sizes must be whole numbers separated by commas, not {args.sizes!r}")
    if any(n < 1 for n in sizes):
        parser.error("--sizes must be 1 or more each")
    set_observation_threads(1)  # the pooled cores' kernel is serial: the same work per car
    batched = bench_batched(CARS, args.seconds)
    print(f"batched, {CARS} cars on one road      {batched:8.0f} steps/s  1.00")
    rows = []
    for n in sizes:
        rate, held = bench_pooled(n, args.seconds)
        rows.append({"roads": n, "steps_per_s": round(rate, 1), "roads_held": round(held, 2),
                     "ratio_vs_batched": round(rate / batched, 3)})  # fmt: skip
        print(f"pooled, {n:4d} roads ({held:5.2f} held)  {rate:8.0f} steps/s  {rate / batched:.2f}")
    result: dict[str, object] = {"batched_steps_per_s": round(batched, 1), "pooled": rows}
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
