"""The demo study of a fresh database: synthetic-human drives against the shipped agent.

Queued with the rest of the first-start seed (`backend/seed.py`): the shipped agent
(`workers/rl/pretrained/agent.pt`) becomes a finished run with one checkpoint, its
evaluation is queued after the synthetic demos, and a `study-clips` job builds the study's
clips after that; the study opens as soon as they are built.
"""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path
from typing import Any

from sqlalchemy.orm import Session

from backend.crud import create_experiment, create_job
from backend.studies import crud as studies
from db import queue
from db.models import Checkpoint, Run

PRETRAINED = Path(__file__).resolve().parents[2] / "workers" / "rl" / "pretrained" / "agent.pt"
PRETRAINED_EXPERIMENT = "shipped-agent"
DEMO_STUDY = "Demo: synthetic humans vs the shipped agent"
# Ahead of the demo training in the queue: the study opens within a minute or two.
PRIORITY = -1
AGENT_ROUNDS = 4
DEMO_CLIPS = 20


def seed_demo_study(
    session: Session, artifact_dir: Path, demos_job_id: int
) -> dict[str, int] | None:
    """Queue the shipped agent's evaluation and the demo study (inside the seed's transaction).

    None when the shipped agent is missing (a trimmed checkout): nothing is queued then.
    """
    if not PRETRAINED.is_file():
        return None
    target = artifact_dir / "pretrained" / "agent.pt"
    target.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(PRETRAINED, target)
    blob = target.read_bytes()
    exp = create_experiment(
        session,
        PRETRAINED_EXPERIMENT,
        "Seeded on first start: the agent shipped in workers/rl/pretrained/ (trained on the "
        "synthetic expert), evaluated for the demo Turing-test study.",
    )
    run = Run(experiment_id=exp.id, name="shipped-agent", status="succeeded", config={})
    session.add(run)
    session.flush()
    session.add(
        Checkpoint(
            run_id=run.id,
            step=0,
            path=str(target.relative_to(artifact_dir)),
            size_bytes=len(blob),
            sha256=hashlib.sha256(blob).hexdigest(),
        )
    )
    # Stochastic: the policy's own variation, as a person's rounds vary.
    ev = create_job(
        session,
        "evaluate",
        {"run_id": run.id, "rounds": AGENT_ROUNDS, "mode": "stochastic"},
        after_job_id=demos_job_id,
        priority=PRIORITY,
    )
    study = studies.create_study(
        session,
        {
            "name": DEMO_STUDY,
            "mode": "single",
            "human_job_id": demos_job_id,
            "evaluation_job_ids": [ev.id],
            "n_clips": DEMO_CLIPS,
            "intro": "",
            "open_when_built": True,
        },
    )
    clips = queue.enqueue(
        session, "study-clips", {"study_id": study.id}, after_job_id=ev.id, priority=PRIORITY
    )
    out: dict[str, Any] = {
        "pretrained_run": run.id,
        "pretrained_evaluate": ev.id,
        "study": study.id,
        "study_clips": clips.id,
    }
    return out
