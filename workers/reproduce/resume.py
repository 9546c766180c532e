"""A local study that was stopped goes on where it stopped: `drivelab reproduce` run again
with the same `--out`.

The `paper` profile trains for longer than a working session on 2 cores (README,
"Reproducing the paper"), and a session's processes end with it. So the local executor
writes what it has after every finished unit (the demos, the fit, each training, each
drive) to `DIR/work/progress/` (the study's `results.json` + `traces.npz` form), and the
trainer checkpoints every `checkpoint_every_updates` updates anyway. A run that finds
that folder keeps every finished unit, resumes an unfinished training from its last
checkpoint (exactly: workers/rl/train.py), and drives only the drives not yet driven.
`--fresh` ignores it and starts over.

A study is resumed only as the same study: the same profile and plan, and the same
`--trained` checkpoints, else its numbers would mix two studies.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from workers.errors import UserError
from workers.pipeline.report import json_safe
from workers.reproduce.plan import Plan
from workers.reproduce.results import RESULTS_FILE, StudyResults, TrainingOutcome

PROGRESS_DIR = "progress"  # under DIR/work/


def progress_dir(work_dir: Path) -> Path:
    return Path(work_dir) / PROGRESS_DIR


def load_progress(work_dir: Path) -> StudyResults | None:
    """The stopped study's results so far, or None when there is none."""
    folder = progress_dir(work_dir)
    if not (folder / RESULTS_FILE).is_file():
        return None
    try:
        return StudyResults.load(folder)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise UserError(
            f"{folder / RESULTS_FILE} cannot be read ({exc}); give --fresh to start the study "
            "over (its finished trainings are retrained)"
        ) from exc


def _same(a: Any, b: Any) -> bool:
    """Equal as stored: tuples and lists, numpy and Python numbers compare alike."""
    return json.dumps(json_safe(a), sort_keys=True) == json.dumps(json_safe(b), sort_keys=True)


def check_resumable(
    previous: StudyResults, plan: Plan, given: dict[str, TrainingOutcome], out: Path
) -> None:
    """Refuse to resume `previous` as a study it is not (one line that says the fix)."""
    name = previous.profile.get("name", "?")
    if not _same(previous.profile, plan.profile.to_dict()) or not _same(
        previous.plan, plan.to_dict()
    ):
        raise UserError(
            f"{out} holds a stopped study of the {name} profile with another plan; give "
            f"--profile {name} to go on with it, another --out, or --fresh to start over"
        )
    before = {k: t.checkpoint for k, t in previous.trainings.items() if t.source is not None}
    now = {k: t.checkpoint for k, t in given.items()}
    if before != now:
        raise UserError(
            f"{out} holds a stopped study with other --trained checkpoints "
            f"({', '.join(f'{k}={v}' for k, v in sorted(before.items())) or 'none'}); give the "
            "same ones to go on with it, another --out, or --fresh to start over"
        )


def describe(previous: StudyResults, plan: Plan) -> str:
    """One line for stderr: how far the stopped study got."""
    trainings = plan.runnable_trainings()
    drives = plan.runnable_evaluations()
    done_t = sum(finished_training(previous, t.id) is not None for t in trainings)
    done_e = len(finished_drives(previous, {e.id for e in drives}))
    return (
        f"going on with the stopped study ({done_t} of {len(trainings)} trainings and "
        f"{done_e} of {len(drives)} drives done; --fresh starts over)"
    )


def finished_training(results: StudyResults, tid: str) -> TrainingOutcome | None:
    """The training's outcome if it finished and its checkpoint is still there."""
    t = results.trainings.get(tid)
    if t is None or t.error is not None or not t.checkpoint:
        return None
    if t.source is None and not Path(t.checkpoint).is_file():
        return None
    return t


def finished_drives(results: StudyResults, ids: set[str]) -> set[str]:
    """Which of the drives `ids` ended without an error."""
    return {e.id for e in results.evaluations if e.id in ids and e.error is None}
