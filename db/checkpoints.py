"""Which checkpoints of a run are kept: the newest few, and the best one by its evaluations.

Each checkpoint is tens of MB; a long training writes hundreds. The number kept is a
training option (`RunConfig.keep_checkpoints`); the checkpoint whose evaluation scored best
(most rounds completed, then fewest collisions) is kept beside them whatever its age, so
the policy worth keeping is never pruned for being old.
"""

from __future__ import annotations

from pathlib import Path

from sqlalchemy import delete, select
from sqlalchemy.orm import Session

from db.models import Checkpoint, Evaluation, Status


def best_evaluated(session: Session, run_id: int) -> int | None:
    """The id of the run's checkpoint with the best succeeded evaluation, or None."""
    return session.scalar(
        select(Evaluation.checkpoint_id)
        .where(
            Evaluation.run_id == run_id,
            Evaluation.status == Status.SUCCEEDED,
            Evaluation.checkpoint_id.is_not(None),
        )
        .order_by(Evaluation.completed.desc(), Evaluation.collisions.asc(), Evaluation.id.desc())
        .limit(1)
    )


def prune(session: Session, run_id: int, keep: int, artifact_dir: Path) -> list[int]:
    """Delete (rows and files) all but the newest `keep` checkpoints and the best evaluated
    one; returns the steps deleted. In the caller's transaction."""
    best = best_evaluated(session, run_id)
    rows = session.scalars(
        select(Checkpoint).where(Checkpoint.run_id == run_id).order_by(Checkpoint.step.desc())
    ).all()
    old = [ck for ck in rows[max(keep, 0) :] if ck.id != best]
    for ck in old:
        (artifact_dir / ck.path).unlink(missing_ok=True)
    if old:
        session.execute(delete(Checkpoint).where(Checkpoint.id.in_([c.id for c in old])))
    return [ck.step for ck in old]
