"""Job kind `evaluate`: drive a checkpoint N rounds, fit the agent's GP, compare with the human.

Stores the agent's rounds as drives (source `agent`), the agent's GP fit, and one
evaluation row with collisions, completed rounds and the similarity measures along s.
"""

from __future__ import annotations

from typing import Any

import numpy as np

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
                track, layout, driver, "agent", k + 1, samples, layout_seed=layout_seed, meta=meta
            )
        )
    return out


def run(params: EvaluateParams, ctx: Any) -> dict[str, Any]:
    from sqlalchemy import select

    from db.models import Checkpoint, Evaluation, GPFit, Run
    from db.store import get_or_create_layout, save_drive
    from workers.gp.driver import DriverGP
    from workers.gp.similarity import compare
    from workers.jobs._common import json_safe
    from workers.rl.checkpoint import load_policy
    from workers.rl.evaluate import evaluate_policy, round_ids
    from workers.sim import BatchedDrivingEnv

    with ctx.db.read() as s:
        run_row = s.get(Run, params.run_id)
        if run_row is None:
            raise ValueError(f"run {params.run_id} does not exist")
        q = select(Checkpoint).where(Checkpoint.run_id == params.run_id)
        if params.checkpoint_step is not None:
            q = q.where(Checkpoint.step == params.checkpoint_step)
        ck = s.scalar(q.order_by(Checkpoint.step.desc()).limit(1))
        if ck is None:
            raise ValueError(
                f"run {params.run_id} has no checkpoint (step {params.checkpoint_step})"
            )
        ck_id, ck_path, ck_step = ck.id, ctx.artifact_dir / ck.path, ck.step
        human_fit_id = run_row.gp_fit_id

    policy, config, state = load_policy(ck_path)
    band = state.get("human_band") or {}
    if not band:
        raise ValueError(f"checkpoint {ck_path} holds no human band")
    if params.track is not None and params.track != config.track:
        raise ValueError(
            f"run {params.run_id} learned on {config.track}; evaluating on {params.track} needs "
            "that track's human GP: evaluate on the run's track (other layouts are fine)"
        )
    layout = params.layout or config.layout
    layout_seed = params.layout_seed if params.layout_seed is not None else config.layout_seed
    ctx.progress(0.05, f"driving {params.rounds} rounds ({params.mode})")
    env = BatchedDrivingEnv(
        1,
        track=config.track,
        layout=layout,
        layout_seed=layout_seed,
        max_rounds=params.rounds,
        autoreset_mode="disabled",
    )
    result = evaluate_policy(
        policy, env, band, params.rounds, params.mode, params.seed, fit_gp=False
    )
    ctx.check_stop()
    length = float(band["track_length_m"])
    ids = round_ids(result.trace, result.attempt) if result.steps else np.zeros(0, dtype=int)
    similarity: dict[str, Any] = {"band": json_safe(result.summary())}
    agent_gp = None
    human_blob = band.get("human_gp")
    if human_blob is not None and np.unique(ids).size >= 2:
        ctx.progress(0.6, "fitting the agent's GP")
        tr = result.trace
        agent_gp = DriverGP(length).fit_arrays(tr["station_in_lap"], tr["D"], tr["V"], ids)
        cmp = compare(DriverGP.from_bytes(human_blob), agent_gp)
        similarity["gp"] = json_safe(cmp.to_dict(curves=True, stride=10))
    driver = f"agent-run{params.run_id}"
    records = agent_drives(
        result.trace,
        ids,
        track=config.track,
        layout=layout,
        layout_seed=layout_seed,
        driver=driver,
        track_length_m=length,
        meta={"run_id": str(params.run_id), "checkpoint_step": str(ck_step), "mode": params.mode},
    )
    with ctx.transaction() as s:
        lay = get_or_create_layout(s, config.track, layout, layout_seed, length)
        ev = Evaluation(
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
        )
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
                driver_id=None,
                source="agent",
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
            from db.models import Drive

            fit.driver_id = s.scalar(select(Drive.driver_id).where(Drive.id == drive_ids[0]))
        out = {
            "evaluation_id": ev.id,
            "collisions": ev.collisions,
            "completed": ev.completed,
            "drives": len(drive_ids),
        }
        ctx.succeed_in(s, out)
    return out
