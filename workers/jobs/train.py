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

from workers.jobs.params import RunConfig, TrainParams

KIND = "train"
Params = TrainParams
KEEP_CHECKPOINTS = 3  # step-stamped copies kept besides last.pt (each is tens of MB)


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


def run(params: TrainParams, ctx: Any) -> dict[str, Any]:
    from sqlalchemy import delete, select

    from db.models import Checkpoint, Run
    from db.store import load_drives
    from workers.jobs._common import driver_gp, latest_expert_fit
    from workers.rl.expert import EXPERT_DIR, Expert, save_expert
    from workers.rl.train import LAST_CHECKPOINT, make_trainer, train

    with ctx.db.read() as s:
        run_row = s.get(Run, params.run_id)
        if run_row is None:
            raise ValueError(f"run {params.run_id} does not exist")
        config = train_config(run_row.config, run_row.seed)
        fit = None
        if run_row.gp_fit_id is not None:
            from db.models import GPFit

            fit = s.get(GPFit, run_row.gp_fit_id)
        if fit is None:
            fit = latest_expert_fit(s, config.track, config.layout, config.layout_seed)
        if fit is None:
            raise ValueError(
                f"no expert GP fit on {config.track}/{config.layout}: queue demos and gp-fit"
            )
        gp_fit_id = fit.id
        gp = driver_gp(fit)
        drives = load_drives(s, list(fit.drive_ids))

    out = run_dir(ctx.artifact_dir, params.run_id)
    out.mkdir(parents=True, exist_ok=True)
    if not (out / EXPERT_DIR / "reference.npz").is_file():
        # The expert from the database (not re-fitted): a resumed run finds it cached.
        import workers.sim as sim
        from workers.rewards.reference import HumanReference
        from workers.rl.expert import N_SAMPLE_PATHS, _road_heading_fn
        from workers.rl.rsi import ReferenceStateSampler

        track = sim.get_track(config.track)
        reference = HumanReference.from_driver_gp(gp, track.length_m, N_SAMPLE_PATHS, config.seed)
        rsi = ReferenceStateSampler.from_drives(
            drives, track.length_m, config.rsi_speed_kmh, _road_heading_fn(track)
        )
        save_expert(Expert(reference, rsi, gp.to_bytes()), out / EXPERT_DIR)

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
    trainer = make_trainer(config, out, meta={"run_id": str(params.run_id)})
    original_save = trainer.save

    def save_and_register(path: str | Path | None = None) -> Path:
        target = Path(original_save(path))
        step = int(trainer.global_step)
        keep = out / "checkpoints" / f"step-{step:010d}.pt"
        shutil.copyfile(target, keep)
        rel = keep.relative_to(ctx.artifact_dir).as_posix()
        with ctx.transaction() as s:
            if (
                s.scalar(
                    select(Checkpoint.id).where(
                        Checkpoint.run_id == params.run_id, Checkpoint.step == step
                    )
                )
                is None
            ):
                s.add(
                    Checkpoint(
                        run_id=params.run_id,
                        step=step,
                        path=rel,
                        size_bytes=keep.stat().st_size,
                        sha256=_sha256(keep),
                    )
                )
            old = s.scalars(
                select(Checkpoint)
                .where(Checkpoint.run_id == params.run_id)
                .order_by(Checkpoint.step.desc())
                .offset(KEEP_CHECKPOINTS)
            ).all()
            for ck in old:
                (ctx.artifact_dir / ck.path).unlink(missing_ok=True)
            if old:
                s.execute(delete(Checkpoint).where(Checkpoint.id.in_([c.id for c in old])))
        ctx.log(f"checkpoint at step {step}")
        return target

    trainer.save = save_and_register  # type: ignore[method-assign]

    def on_metrics(row: dict[str, Any]) -> None:
        ctx.record_metrics(int(row["global_step"]), _metric_values(row))

    summary = train(
        config,
        out,
        progress=lambda done, total: ctx.progress(done / max(total, 1), f"step {done}/{total}"),
        should_stop=ctx.should_stop,
        on_metrics=on_metrics,
        resume=resume,
        trainer=trainer,
    )
    if not summary["finished"]:
        ctx.check_stop()  # stopped early: cancelled, or the worker is shutting down
        raise RuntimeError("training stopped early without a stop request")
    from workers.jobs._common import json_safe

    result = json_safe(
        {
            "global_step": summary["global_step"],
            "updates": summary["updates"],
            "episodes": summary["episodes"],
            "last": summary["last"],
        }
    )
    with ctx.transaction() as s:
        row = s.get(Run, params.run_id)
        assert row is not None
        row.last_step = max(row.last_step, int(summary["global_step"]))
        ctx.succeed_in(s, result)
    return result
