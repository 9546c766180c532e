"""Job kind `train`: PPO-MDN training of one run, resumable from its last checkpoint.

Metrics go to the database as each update finishes (keyed by run and step, so the updates
that a resumed run replays are not stored twice); every checkpoint the trainer writes is
registered with its size and checksum. A requeued job (its worker died, or was stopped)
resumes from `checkpoints/last.pt` in the run's artifact folder.
"""

from __future__ import annotations

import hashlib
import math
import shutil
from pathlib import Path
from typing import Any

from workers.errors import UserError
from workers.jobs.params import RunConfig, TrainParams
from workers.rl.callbacks import Callback

KIND = "train"
Params = TrainParams
# Step-stamped copies kept besides last.pt (each is tens of MB), for a run whose config
# predates the option; the best evaluated one is kept besides (`db.checkpoints`).
KEEP_CHECKPOINTS: int = RunConfig.model_fields["keep_checkpoints"].default


def run_dir(artifact_dir: Path, run_id: int) -> Path:
    return artifact_dir / "runs" / str(run_id)


def train_config(run_config: dict[str, Any], seed: int) -> Any:
    """The learner's TrainConfig of a run (RunConfig fields + overrides)."""
    from workers.rl.config import TrainConfig

    rc = RunConfig.model_validate(run_config)
    return TrainConfig.from_dict(rc.learner_options(seed))


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _metric_values(row: dict[str, Any]) -> dict[str, float]:
    out: dict[str, float] = {}
    for k, v in row.items():
        if k == "global_step" or isinstance(v, bool) or not isinstance(v, int | float):
            continue
        if math.isfinite(float(v)):
            out[k] = float(v)
    return out


class _JobCallback(Callback):
    """Metrics to the database as each update finishes, every checkpoint registered (the
    newest KEEP_CHECKPOINTS kept), progress, and the job's stop request."""

    def __init__(self, ctx: Any, run_id: int, out: Path) -> None:
        self.ctx, self.run_id, self.out = ctx, run_id, out

    def on_update(self, trainer: Any, row: dict[str, Any]) -> None:
        self.ctx.record_metrics(int(row["global_step"]), _metric_values(row))
        done, total = trainer.global_step, trainer.config.total_steps
        self.ctx.progress(done / max(total, 1), f"step {done}/{total}")

    def should_stop(self, trainer: Any) -> bool:
        return bool(self.ctx.should_stop())

    def on_checkpoint(self, trainer: Any, path: Path) -> None:
        register_checkpoint(self.ctx, self.run_id, self.out, path, int(trainer.global_step))


def register_checkpoint(ctx: Any, run_id: int, out: Path, last: Path, step: int) -> None:
    """A step-stamped copy of `last`, as a Checkpoint row; older copies beyond the newest
    KEEP_CHECKPOINTS are deleted (file and row)."""
    from sqlalchemy import select

    from db import checkpoints
    from db.models import Checkpoint, Run

    keep = out / "checkpoints" / f"step-{step:010d}.pt"
    shutil.copyfile(last, keep)
    rel = keep.relative_to(ctx.artifact_dir).as_posix()
    with ctx.transaction() as s:
        known = s.scalar(
            select(Checkpoint.id).where(Checkpoint.run_id == run_id, Checkpoint.step == step)
        )
        if known is None:
            s.add(Checkpoint(run_id=run_id, step=step, path=rel,
                             size_bytes=keep.stat().st_size, sha256=_sha256(keep)))  # fmt: skip
        # The run's own count (a training option), and the best evaluated one besides.
        run_row = s.get(Run, run_id)
        keep_n = (run_row.config if run_row else {}).get("keep_checkpoints", KEEP_CHECKPOINTS)
        checkpoints.prune(s, run_id, int(keep_n), ctx.artifact_dir)
    ctx.log(f"checkpoint at step {step}")


def run(params: TrainParams, ctx: Any) -> dict[str, Any]:
    from db.models import GPFit, Run
    from db.store import load_drives
    from workers.jobs._common import driver_gp, json_safe, latest_expert_fit
    from workers.pipeline import expert as pipeline_expert
    from workers.pipeline.training import setup_training
    from workers.rl.train import LAST_CHECKPOINT, train

    # 1. load from the database
    with ctx.db.read() as s:
        run_row = s.get(Run, params.run_id)
        if run_row is None:
            raise UserError(f"run {params.run_id} does not exist")
        config = train_config(run_row.config, run_row.seed)
        fit = s.get(GPFit, run_row.gp_fit_id) if run_row.gp_fit_id is not None else None
        if fit is None:
            fit = latest_expert_fit(s, config.track, config.layout, config.layout_seed)
        if fit is None:
            raise UserError(
                f"no expert GP fit on {config.track}/{config.layout}: queue demos and gp-fit"
            )
        gp_fit_id = fit.id
        gp = driver_gp(fit)
        drives = load_drives(s, list(fit.drive_ids))

    # 2. the pipeline: the expert from the database (not re-fitted; a resumed run finds it
    # cached in its folder), the trainer, the training
    out = run_dir(ctx.artifact_dir, params.run_id)
    out.mkdir(parents=True, exist_ok=True)
    expert = pipeline_expert.training_expert(config, out, drives=drives, gp=gp)
    with ctx.transaction() as s:
        row = s.get(Run, params.run_id)
        assert row is not None
        row.gp_fit_id = gp_fit_id
        row.status = "running"
    last = out / LAST_CHECKPOINT
    resume = last if last.is_file() else None
    ctx.log(
        f"{'resuming from ' + str(resume) if resume else 'starting'}; {config.total_steps} steps"
    )
    trainer = setup_training(config, out, expert=expert, meta={"run_id": str(params.run_id)})
    summary = train(trainer, [_JobCallback(ctx, params.run_id, out)], resume=resume)
    if not summary["finished"]:
        ctx.check_stop()  # stopped early: cancelled, or the worker is shutting down
        raise RuntimeError("training stopped early without a stop request")

    # 3. store
    result = json_safe({k: summary[k] for k in ("global_step", "updates", "episodes", "last")})
    with ctx.transaction() as s:
        row = s.get(Run, params.run_id)
        assert row is not None
        row.last_step = max(row.last_step, int(summary["global_step"]))
        ctx.succeed_in(s, result)
    return result
