"""The study's stages in order, timed, whichever executor runs them (local or service)."""

from __future__ import annotations

import datetime
import os
import time
from collections.abc import Callable
from typing import Any, Protocol

from workers.reproduce.plan import Plan
from workers.reproduce.results import StudyResults

STAGES = ("demos", "gp-fit", "train", "evaluate", "generalize")


class Executor(Protocol):
    name: str
    # Set by run_study: an executor calls it after each finished unit (a training, a
    # drive), so that a stopped study can go on from there (workers/reproduce/resume.py).
    checkpoint: Callable[[], None]

    def demos(self, results: StudyResults) -> None: ...
    def fit(self, results: StudyResults) -> None: ...
    def train_all(self, results: StudyResults) -> None: ...
    def evaluate_stage(self, results: StudyResults, stage: str) -> None: ...


def run_study(
    plan: Plan,
    executor: Executor,
    previous: StudyResults | None = None,
    persist: Callable[[StudyResults], None] | None = None,
) -> StudyResults:
    """demos -> gp-fit -> trainings -> evaluations -> generalization; each stage's wall
    time goes to `stage_seconds` (what the paper profile's estimate is scaled from).

    `previous`: a stopped study's results (workers/reproduce/resume.py), which this run
    completes; its stage times are added to. `persist` stores the results so far; it runs
    at every `executor.checkpoint()` and after each stage."""
    if previous is None:
        results = StudyResults(plan.profile.to_dict(), plan.to_dict(), executor.name)
    else:
        results = previous
        when = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
        results.notes.append(
            f"resumed at {when}: the stages' times are the sums over the runs that made them"
        )
    clock: dict[str, Any] = {"stage": None, "before": 0.0, "t0": 0.0}

    def checkpoint() -> None:
        if clock["stage"] is not None:
            results.stage_seconds[clock["stage"]] = clock["before"] + (
                time.perf_counter() - clock["t0"]
            )
        if persist is not None:
            persist(results)

    executor.checkpoint = checkpoint
    steps: list[tuple[str, Callable[[], None]]] = [
        ("demos", lambda: executor.demos(results)),
        ("gp-fit", lambda: executor.fit(results)),
        ("train", lambda: executor.train_all(results)),
        ("evaluate", lambda: executor.evaluate_stage(results, "evaluate")),
        ("generalize", lambda: executor.evaluate_stage(results, "generalize")),
    ]
    load = os.getloadavg()[0]
    for stage, step in steps:
        clock.update(stage=stage, before=results.stage_seconds.get(stage, 0.0),
                     t0=time.perf_counter())  # fmt: skip
        step()
        checkpoint()
    clock["stage"] = None
    # Rates on a shared machine depend on its load: say it beside every timing.
    results.notes.append(
        f"load average (1 min) {load:.1f} at the start, {os.getloadavg()[0]:.1f} at the end, "
        f"on {os.cpu_count()} cores"
    )
    return results
