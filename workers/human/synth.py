"""Synthetic participants driving sessions in the simulator, recorded as drives.

Each participant drives practice rounds and then recorded rounds in one continuous
session from the start line, like the paper's experiment (2 practice + 8 recorded rounds
at 10 Hz). Everything recorded comes from the simulator stepping the driver's commands.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures.process import BrokenProcessPool
from functools import cache
from typing import Any

import numpy as np

from workers.human.drive import COLUMNS, Drive, DriveSource, sample_row
from workers.human.driver import SyntheticDriver
from workers.human.plan import plan_session
from workers.human.profiles import (
    DEFAULT_PROFILES,
    SESSION_PRACTICE_ROUNDS,
    SESSION_ROUNDS,
    Profile,
)
from workers.sim import DrivingEnv, get_layout, get_track

Progress = Callable[[float, str], None]
START_SPEED_FRACTION = 0.8  # the session starts rolling at this share of cruise speed
DEFAULT_SESSION_JOBS = 2  # processes for the default experiment (4 sessions, a minute on 1 core)


def record_session(
    profile: Profile,
    track: str = "paper",
    layout: str = "paper17",
    layout_seed: int | None = None,
    practice_rounds: int = SESSION_PRACTICE_ROUNDS,
    rounds: int = SESSION_ROUNDS,
    seed: int = 0,
    progress: Callable[[float], None] | None = None,
    lookahead_m: float | None = None,
) -> list[Drive]:
    """One participant's session, split into rounds at the start line. `lookahead_m`: how
    far ahead the participant knows the road (None: the whole layout, as ever; see
    `workers.human.plan`); a limited one is recorded in each drive's meta."""
    if rounds < 1 or practice_rounds < 0:
        raise ValueError("rounds must be >= 1 and practice_rounds >= 0")
    total = practice_rounds + rounds
    t = get_track(track)
    lay = get_layout(layout, t, layout_seed)
    rng = np.random.default_rng(seed)
    plan = plan_session(t, lay, profile, total, rng, lookahead_m)
    driver = SyntheticDriver(profile, t, plan, rng)
    env = DrivingEnv(t, lay, max_rounds=total)
    start_d, _ = plan.at(0.0)
    _, info = env.reset(
        seed=seed,
        options={
            "station_m": 0.0,
            "track_position_m": start_d,
            "speed_kmh": START_SPEED_FRACTION * float(plan.round_cruise_kmh[0]),
        },
    )
    rows = [sample_row(info, 0)]
    step, end_reason = 0, ""
    while True:
        _, _, term, trunc, info = env.step(driver.act(info))
        step += 1
        rows.append(sample_row(info, step))
        if progress is not None and step % 200 == 0:
            progress(min(info["s"] / (total * t.length_m), 1.0))
        if term or trunc:
            end_reason = info["end_reason"]
            break
    data = np.array(rows)
    drives = []
    for r in range(total):
        sel = data[:, COLUMNS.index("lap")] == r
        if not sel.any():
            break
        chunk = data[sel]
        samples = {c: chunk[:, i].copy() for i, c in enumerate(COLUMNS)}
        samples["t_s"] -= samples["t_s"][0]
        completed = r < total - 1 or end_reason == "rounds_completed"
        meta = {"seed": str(seed), "profile": profile.name}
        if lookahead_m is not None:
            meta["lookahead_m"] = f"{lookahead_m:g}"
        if not completed or (end_reason != "rounds_completed" and sel[-1]):
            meta["end_reason"] = end_reason
        drives.append(
            Drive(
                track=track,
                layout=layout,
                layout_seed=lay.seed,
                driver=profile.name,
                source=DriveSource.SYNTHETIC,
                round=r + 1,
                practice=r < practice_rounds,
                samples=samples,
                meta=meta,
            )
        )
    return drives


def synthesize(
    participants: Sequence[Profile] = DEFAULT_PROFILES,
    track: str = "paper",
    layout: str = "paper17",
    layout_seed: int | None = None,
    practice_rounds: int = SESSION_PRACTICE_ROUNDS,
    rounds: int = SESSION_ROUNDS,
    seed: int = 0,
    progress: Progress | None = None,
    lookahead_m: float | None = None,
    jobs: int = 1,
) -> list[Drive]:
    """Sessions of every participant; participant i uses seed + i. `lookahead_m`: as in
    `record_session` (None: the whole layout known). `jobs` > 1: the sessions are driven in
    that many spawned processes, the same drives (each session has its own seed); progress
    is then told per finished participant. A daemonic process, or a pool that cannot start
    (a script that calls this at import, without a main guard), drives them in this one."""
    n = len(participants)
    if jobs > 1 and n > 1 and _may_spawn():
        args = [(p, track, layout, layout_seed, practice_rounds, rounds, seed + i, None,
                 lookahead_m) for i, p in enumerate(participants)]  # fmt: skip
        try:
            return _sessions_in_processes(args, min(jobs, n), progress)
        except BrokenProcessPool:
            pass
    out: list[Drive] = []
    for i, profile in enumerate(participants):

        def part(frac: float, i: int = i, name: str = profile.name) -> None:
            if progress is not None:
                progress((i + frac) / n, f"{name} driving")

        out += record_session(
            profile, track, layout, layout_seed, practice_rounds, rounds, seed + i, part,
            lookahead_m,
        )  # fmt: skip
        if progress is not None:
            progress((i + 1) / n, f"{profile.name} done")
    return out


def _may_spawn() -> bool:
    """A daemonic process may not have children (multiprocessing refuses it), and a spawned
    child re-imports the caller's main script: one read from stdin (`<stdin>`) cannot be,
    and each child would print that traceback before the pool broke."""
    import multiprocessing
    import os
    import sys

    main_file = getattr(sys.modules.get("__main__"), "__file__", None)
    if main_file is not None and not os.path.exists(main_file):
        return False
    return not multiprocessing.current_process().daemon


def _sessions_in_processes(
    args: list[tuple[Any, ...]], jobs: int, progress: Progress | None
) -> list[Drive]:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    ctx = multiprocessing.get_context("spawn")  # the caller may hold threads (torch, BLAS)
    sessions: list[list[Drive]] = [[] for _ in args]
    with ProcessPoolExecutor(jobs, mp_context=ctx) as pool:
        futures = {pool.submit(record_session, *a): i for i, a in enumerate(args)}
        for done, fut in enumerate(as_completed(futures), start=1):
            i = futures[fut]
            sessions[i] = fut.result()
            if progress is not None:
                progress(done / len(args), f"{args[i][0].name} done")
    return [d for session in sessions for d in session]


@cache
def _default_session(seed: int) -> tuple[Drive, ...]:
    return tuple(synthesize(seed=seed, jobs=min(DEFAULT_SESSION_JOBS, os.cpu_count() or 1)))


def default_session(seed: int = 0) -> list[Drive]:
    """The default experiment: every default participant's session (2 practice + 8 recorded
    rounds) on `paper` with `paper17`, participant i with seed + i. Cached per process (a
    minute of driving on 2 cores; the expert, the scorecard and the tests all start from
    it), so the drives are shared: read them, do not change them."""
    return list(_default_session(seed))


@cache
def _default_expert(seed: int) -> tuple[Drive, ...]:
    from workers.human.expert import select_expert

    drives = default_session(seed)
    choice = select_expert(drives)
    return tuple(d for d in drives if d.driver == choice.driver and not d.practice)


def default_expert_drives(seed: int = 0) -> list[Drive]:
    """The default synthetic expert's 8 recorded rounds on `paper` with `paper17`."""
    return list(_default_expert(seed))
