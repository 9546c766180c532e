"""Job kind `gp-fit`: fit D(s), V(s) of one driver's drives and store both fits."""

from __future__ import annotations

from typing import Any

from workers.jobs.params import GPFitParams

KIND = "gp-fit"
Params = GPFitParams


def run(params: GPFitParams, ctx: Any) -> dict[str, Any]:
    from sqlalchemy import select, update

    from db.models import Driver, GPFit
    from db.store import find_drives, load_drive
    from workers.gp.driver import DriverGP
    from workers.jobs._common import expert_of, json_safe, place_ids
    from workers.sim import get_track

    with ctx.db.read() as s:
        driver = params.driver
        source = "person" if params.people_only else params.source
        if params.people_only and source != (params.source or "person"):
            raise ValueError("people_only fits person drives: leave source empty or 'person'")
        if driver is None and params.people_only:
            driver = _person_expert(s, params, ctx)
        if driver is None:
            expert = expert_of(s, params.track, params.layout, params.layout_seed)
            if expert is None:
                raise ValueError(
                    f"no expert on {params.track}/{params.layout}: queue a demos job first, "
                    "or name a driver"
                )
            driver = expert.name
        rows = [
            d
            for d in find_drives(
                s,
                track=params.track,
                layout=params.layout,
                driver=driver,
                source=source,
                include_practice=params.include_practice,
            )
        ]
        ids = place_ids(s, params.track, params.layout, params.layout_seed)
        rows = [d for d in rows if ids is not None and d.layout_id == ids[1]]
        if not rows:
            raise ValueError(f"driver {driver!r} has no drives on {params.track}/{params.layout}")
        records = [load_drive(s, d) for d in rows]
        driver_id, layout_id = rows[0].driver_id, rows[0].layout_id
    length = get_track(params.track).length_m
    ctx.log(f"fitting {len(records)} drives of {driver}")
    gp = DriverGP(length).fit(
        records, progress=lambda f, m="": (ctx.progress(0.98 * f, m or "fitting"), ctx.check_stop())
    )
    summary = json_safe({**gp.summary(), "rounds": gp.rounds_})
    with ctx.transaction() as s:
        # The row the service made when it queued the job (its id was the answer), else new.
        fit = s.scalar(select(GPFit).where(GPFit.job_id == ctx.job_id, GPFit.d_model.is_(None)))
        if fit is None:
            fit = GPFit()
            s.add(fit)
        fit.name = params.name or f"{driver} on {params.track}/{params.layout}"
        fit.layout_id = layout_id
        fit.driver_id = driver_id
        fit.source = source or records[0].source
        fit.drive_ids = [d.id for d in rows]
        fit.track_length_m = float(length)
        fit.d_model = gp.D_.to_bytes()
        fit.v_model = gp.V_.to_bytes()
        fit.summary = summary
        fit.job_id = ctx.job_id
        if params.people_only and params.driver is None:
            # Marked with the fit, in one transaction: trainings take the newest expert's fit.
            s.execute(update(Driver).where(Driver.id == driver_id).values(expert=True))
        s.flush()
        result = {"gp_fit_id": fit.id, "driver": driver, "drives": len(rows)}
        ctx.succeed_in(s, result)
    return result


def _person_expert(session: Any, params: GPFitParams, ctx: Any) -> str:
    """The expert selection among the people who drove this place (the demos job's rule)."""
    from db.store import find_drives, load_drive
    from workers.human.expert import select_expert
    from workers.jobs._common import place_ids

    ids = place_ids(session, params.track, params.layout, params.layout_seed)
    rows = [
        d
        for d in find_drives(session, track=params.track, layout=params.layout, source="person")
        if ids is not None and d.layout_id == ids[1]
    ]
    if not rows:
        raise ValueError(
            f"nobody has driven {params.track}/{params.layout} yet: drive it on the Drive page"
        )
    choice = select_expert([load_drive(session, d) for d in rows])
    ctx.log(f"expert among people: {choice.driver}")
    return choice.driver
