"""Job kind `demos`: synthetic participants drive sessions; the steadiest is the expert."""

from __future__ import annotations

from typing import Any

from workers.jobs.params import DemosParams

KIND = "demos"
Params = DemosParams


def run(params: DemosParams, ctx: Any) -> dict[str, Any]:
    from dataclasses import replace

    from sqlalchemy import update

    from db.models import Driver
    from db.store import get_or_create_driver, save_drive
    from workers.human.drive import DriveSource
    from workers.human.expert import select_expert
    from workers.human.profiles import get_profiles
    from workers.human.synth import synthesize
    from workers.sim import get_track

    profiles = get_profiles(params.participants)
    # Names carry the job's prefix so two demo sets never mix in one driver.
    profiles = tuple(replace(p, name=f"{params.prefix}-{p.name}") for p in profiles)
    sight = "the whole layout" if params.lookahead_m is None else f"{params.lookahead_m:g} m"
    ctx.log(f"{len(profiles)} participants x {params.rounds} rounds on {params.track}, "
            f"knowing {sight} ahead")  # fmt: skip
    drives = synthesize(
        profiles,
        track=params.track,
        layout=params.layout,
        layout_seed=params.layout_seed,
        practice_rounds=params.practice_rounds,
        rounds=params.rounds,
        seed=params.seed,
        lookahead_m=params.lookahead_m,
        progress=lambda f, m: (ctx.progress(0.95 * f, m), ctx.check_stop()),
    )
    choice = select_expert(drives)
    length = get_track(params.track).length_m
    with ctx.transaction() as s:
        ids = [save_drive(s, d, length_m=length).id for d in drives]
        expert = get_or_create_driver(s, choice.driver, DriveSource.SYNTHETIC.value)
        # One expert per demo set: the newest selection is the one trainings use.
        s.execute(update(Driver).where(Driver.id == expert.id).values(expert=True))
        result = {
            "drives": len(ids),
            "drive_ids": [ids[0], ids[-1]],
            "expert": choice.driver,
            "lookahead_m": params.lookahead_m,
            "selection": _selection_summary(choice),
        }
        ctx.succeed_in(s, result)
    return result


def _selection_summary(choice: Any) -> dict[str, Any]:
    from workers.jobs._common import json_safe

    if hasattr(choice, "to_dict"):
        return json_safe(choice.to_dict())
    return json_safe({k: v for k, v in vars(choice).items() if not k.startswith("_")})
