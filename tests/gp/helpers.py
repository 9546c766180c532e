"""Drives built from the synthetic generator, in workers.human's drive format."""

from __future__ import annotations

import numpy as np

from tests.gp.synthetic import SyntheticRounds
from workers.human.drive import COLUMNS, Drive
from workers.sim import get_track


def rounds_to_drives(
    r: SyntheticRounds,
    driver: str = "synthetic-expert",
    practice_rounds: int = 0,
    with_positions: bool = False,
) -> list[Drive]:
    """One Drive per round; the first `practice_rounds` rounds are marked practice."""
    drives = []
    for i, rid in enumerate(np.unique(r.round_ids)):
        sel = r.round_ids == rid
        n = int(sel.sum())
        samples = {c: np.zeros(n) for c in COLUMNS}
        samples["t_s"] = np.arange(n) / 10.0
        # Stations cumulative over the session, like a recorded session.
        samples["s_m"] = r.s_m[sel] + i * r.track_length_m
        samples["lap"] = np.full(n, float(i))
        samples["D_m"] = r.D_m[sel]
        samples["V_kmh"] = r.V_kmh[sel]
        if with_positions:
            # Positions where the station and D put the car (the CSV reader checks them).
            track = get_track("paper")
            poses = np.array(
                [track.pose(s, d) for s, d in zip(r.s_m[sel], r.D_m[sel], strict=True)]
            )
            samples["x_m"], samples["y_m"], samples["heading_rad"] = poses.T
        drives.append(
            Drive(
                track="paper",
                layout="paper17",
                driver=driver,
                source="synthetic",
                round=int(rid),
                samples=samples,
                practice=i < practice_rounds,
            )
        )
    return drives
