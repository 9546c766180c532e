"""The study's stages in order, timed, whichever executor runs them (local or service)."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from typing import Protocol

from workers.reproduce.plan import Plan
from workers.reproduce.results import StudyResults

STAGES = ("demos", "gp-fit", "train", "evaluate", "generalize")


class Executor(Protocol):
    name: str

    def demos(self, results: StudyResults) -> None: ...
    def fit(self, results: StudyResults) -> None: ...
    def train_all(self, results: StudyResults) -> None: ...
    def evaluate_stage(self, results: StudyResults, stage: str) -> None: ...


def run_study(plan: Plan, executor: Executor) -> StudyResults:
    """demos -> gp-fit -> trainings -> evaluations -> generalization; each stage's wall
    time goes to `stage_seconds` (what the paper profile's estimate is scaled from)."""
    results = StudyResults(plan.profile.to_dict(), plan.to_dict(), executor.name)
    steps: list[tuple[str, Callable[[], None]]] = [
        ("demos", lambda: executor.demos(results)),
        ("gp-fit", lambda: executor.fit(results)),
        ("train", lambda: executor.train_all(results)),
        ("evaluate", lambda: executor.evaluate_stage(results, "evaluate")),
        ("generalize", lambda: executor.evaluate_stage(results, "generalize")),
    ]
    load = os.getloadavg()[0]
    for stage, step in steps:
        t0 = time.perf_counter()
        step()
        results.stage_seconds[stage] = time.perf_counter() - t0
    # Rates on a shared machine depend on its load: say it beside every timing.
    results.notes.append(
        f"load average (1 min) {load:.1f} at the start, {os.getloadavg()[0]:.1f} at the end, "
        f"on {os.cpu_count()} cores"
    )
    return results
