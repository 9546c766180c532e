"""Job kind `evaluate`: drive a checkpoint N rounds, fit the agent's GP, compare with the human.

Stores the agent's rounds as drives (source `agent`), the agent's GP fit, and one
evaluation row with collisions, completed rounds and the similarity measures along s
(`similarity["band"]`: the summary, with `barricades_total/passed/hit` and the
per-barricade rows; with `scorecard`, `similarity["scorecard"]`: the ranked rows). Any
road: on another than the run's the band is the synthetic expert's of that road
(`workers.pipeline.road_expert`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from workers.errors import UserError
from workers.human.drive import DriveSource
from workers.jobs.params import EvaluateParams

KIND = "evaluate"
Params = EvaluateParams


def agent_drives(
    trace: dict[str, np.ndarray],
    ids: np.ndarray,
    *,
    track: str,
    layout: str,
    layout_seed: int | None,
    driver: str,
    track_length_m: float,
    meta: dict[str, str],
) -> list[Any]:
    """One `Drive` record per driven round of the agent's trace."""
    from workers.human.drive import SAMPLE_RATE_HZ, Drive

    out = []
    for k, rid in enumerate(np.unique(ids)):
        m = ids == rid
        n = int(m.sum())
        if n < 2:
            continue
        s = trace["s"][m]
        samples = {
            "t_s": np.arange(n) / SAMPLE_RATE_HZ,
            "s_m": s,
            "lap": np.floor(s / track_length_m),
            "x_m": trace["x"][m],
            "y_m": trace["y"][m],
            "heading_rad": trace["heading"][m],
            "D_m": trace["D"][m],
            "V_kmh": trace["V"][m],
            "steering": trace["steering"][m],
            "torque": trace["torque"][m],
        }
        out.append(
            Drive(
                track,
                layout,
                driver,
                DriveSource.AGENT,
                k + 1,
                samples,
                layout_seed=layout_seed,
                meta=meta,
            )
        )
    return out


def run(params: EvaluateParams, ctx: Any) -> dict[str, Any]:
    from sqlalchemy import select

    from db.models import Checkpoint, Drive, Evaluation, GPFit, Run
    from db.store import get_or_create_layout, save_drive
    from workers.jobs._common import json_safe
    from workers.pipeline.evaluation import evaluate_checkpoint
    from workers.rl.evaluate import round_ids

    # 1. load from the database
    with ctx.db.read() as s:
        run_row = s.get(Run, params.run_id)
        if run_row is None:
            raise UserError(f"run {params.run_id} does not exist")
        q = select(Checkpoint).where(Checkpoint.run_id == params.run_id)
        if params.checkpoint_step is not None:
            q = q.where(Checkpoint.step == params.checkpoint_step)
        ck = s.scalar(q.order_by(Checkpoint.step.desc()).limit(1))
        if ck is None:
            raise UserError(
                f"run {params.run_id} has no checkpoint (step {params.checkpoint_step})"
            )
        ck_id, ck_path, ck_step = ck.id, ctx.artifact_dir / ck.path, ck.step
        human_fit_id = run_row.gp_fit_id

    # 2. the pipeline: drive, measure, fit the agent's GP and compare it with the human's
    ctx.progress(0.05, f"driving {params.rounds} rounds ({params.mode})")

    def expert_progress(frac: float, text: str) -> None:
        # A new road's synthetic expert is driven first (minutes, once): 5-50 % of the job.
        ctx.progress(0.05 + 0.45 * frac, text)

    ev_ = evaluate_checkpoint(
        ck_path, params.rounds, params.mode, params.seed,
        track=params.track, layout=params.layout, layout_seed=params.layout_seed,
        random_starts=params.random_starts, scorecard=params.scorecard,
        human_band=params.human_band, std_scale=params.std_scale,
        progress=expert_progress,
    )  # fmt: skip
    ctx.check_stop()
    result = ev_.result
    from workers.sim import get_track

    length = float(get_track(ev_.track).length_m)  # also without a band (human_band=False)
    ids = round_ids(result.trace, result.attempt) if result.steps else np.zeros(0, dtype=int)
    similarity: dict[str, Any] = {"band": json_safe(result.summary())}
    if result.scorecard is not None:
        similarity["scorecard"] = json_safe(result.scorecard)
    if result.comparison is not None:
        similarity["gp"] = json_safe(result.comparison.to_dict(curves=True, stride=10))
    driver = f"agent-run{params.run_id}"
    records = agent_drives(
        result.trace,
        ids,
        track=ev_.track,
        layout=ev_.layout,
        layout_seed=ev_.layout_seed,
        driver=driver,
        track_length_m=length,
        meta={"run_id": str(params.run_id), "checkpoint_step": str(ck_step), "mode": params.mode},
    )

    # 3. store
    agent_gp = result.agent_gp
    with ctx.transaction() as s:
        lay = get_or_create_layout(s, ev_.track, ev_.layout, ev_.layout_seed, length)
        # The row the service made when it queued the job (its id was the answer), else new.
        ev = s.scalar(select(Evaluation).where(Evaluation.job_id == ctx.job_id)) or Evaluation()
        for key, value in dict(
            run_id=params.run_id,
            checkpoint_id=ck_id,
            layout_id=lay.id,
            mode=params.mode,
            rounds=params.rounds,
            collisions=int(result.collisions),
            completed=int(result.rounds_completed),
            human_gp_fit_id=human_fit_id,
            similarity=similarity,
            job_id=ctx.job_id,
        ).items():
            setattr(ev, key, value)
        s.add(ev)
        s.flush()
        drive_ids = [
            save_drive(s, r, length_m=length, run_id=params.run_id, evaluation_id=ev.id).id
            for r in records
        ]
        if agent_gp is not None and drive_ids:
            fit = GPFit(
                name=f"{driver} step {ck_step} ({params.mode})",
                layout_id=lay.id,
                driver_id=s.scalar(select(Drive.driver_id).where(Drive.id == drive_ids[0])),
                source=DriveSource.AGENT.value,
                drive_ids=drive_ids,
                track_length_m=length,
                d_model=agent_gp.D_.to_bytes(),
                v_model=agent_gp.V_.to_bytes(),
                summary=json_safe(agent_gp.summary()),
                job_id=ctx.job_id,
            )
            s.add(fit)
            s.flush()
            ev.agent_gp_fit_id = fit.id
        out = {
            "evaluation_id": ev.id,
            "collisions": ev.collisions,
            "completed": ev.completed,
            "drives": len(drive_ids),
        }
        ctx.succeed_in(s, out)
    return out
