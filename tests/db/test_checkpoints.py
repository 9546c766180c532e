"""How many checkpoints a run keeps: its own count, and the best evaluated one besides."""

from __future__ import annotations

from pathlib import Path

from sqlalchemy import select

from db import Database, checkpoints
from db.models import Checkpoint, Evaluation
from tests.db.fixtures import make_run


def test_prune_keeps_the_newest_and_the_best_evaluated(db: Database, tmp_path: Path) -> None:
    run_id = make_run(db)
    with db.write() as s:
        ids = {}
        for step in range(1, 7):
            (tmp_path / f"{step}.pt").write_bytes(b"x")
            ck = Checkpoint(run_id=run_id, step=step, path=f"{step}.pt", size_bytes=1, sha256="")
            s.add(ck)
            s.flush()
            ids[step] = ck.id
        # Step 2 drove best; step 5 worse; a queued evaluation (no numbers yet) counts not.
        for step, completed, collisions, status in (
            (2, 7, 0, "succeeded"),
            (5, 7, 3, "succeeded"),
            (1, 0, 0, "queued"),
        ):
            s.add(
                Evaluation(
                    run_id=run_id,
                    checkpoint_id=ids[step],
                    mode="deterministic",
                    rounds=7,
                    completed=completed,
                    collisions=collisions,
                    status=status,
                )
            )
    with db.write() as s:
        assert checkpoints.prune(s, run_id, keep=2, artifact_dir=tmp_path) == [4, 3, 1]
    with db.read() as s:
        kept = s.scalars(select(Checkpoint.step).where(Checkpoint.run_id == run_id)).all()
    assert sorted(kept) == [2, 5, 6]
    assert sorted(p.name for p in tmp_path.glob("*.pt")) == ["2.pt", "5.pt", "6.pt"]
