"""`drivelab bench NAME [ARGS]`: run one of the project's benchmarks.

Each benchmark is also `python -m MODULE [ARGS]`; `drivelab bench NAME --help` shows its
own options. One registry: a later benchmark adds its line here.
"""

from __future__ import annotations

import argparse
import importlib
from typing import Any

BENCHMARKS: dict[str, str] = {
    "sim": "workers.sim.bench",  # simulator steps/s, single and batched
    "pool": "workers.sim.bench_pool",  # pooled simulator steps/s against the pool's size
    "threads": "workers.sim.bench_threads",  # ray kernel threads, idle and loaded
    "gp": "workers.gp.bench",  # GP fit time and accuracy against exact scikit-learn
    "rl": "workers.rl.bench",  # PPO-MDN from scratch: learning curve and evaluation
    "update": "workers.rl.bench_update",  # one PPO update, fp32 against bf16 autocast
    "api": "backend.bench",  # the service under a poll storm
    "drive": "backend.drive.bench",  # drive page: key-to-frame latency, fps, CPU per session
    "voting": "backend.studies.bench",  # Turing test: concurrent voters, p99, nothing lost
    "chart": "backend.chart_bench",  # dashboard charts in Chromium: draw, append, update latency
}


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "bench",
        help="run a benchmark: " + ", ".join(BENCHMARKS),
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "name",
        choices=sorted(BENCHMARKS),
        help="which benchmark: "
        + "; ".join(f"{k} (python -m {v})" for k, v in sorted(BENCHMARKS.items())),
    )
    p.add_argument(
        "bench_args",
        nargs=argparse.REMAINDER,
        metavar="ARGS",
        help="the benchmark's own options (see drivelab bench NAME --help)",
    )
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    module = importlib.import_module(BENCHMARKS[args.name])
    result = module.main(list(args.bench_args))
    # Some benchmarks return their report (a dict) rather than an exit status.
    return result if isinstance(result, int) else 0
