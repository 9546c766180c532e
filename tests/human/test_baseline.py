"""The scripted baseline drives a round of the paper's road without hitting anything."""

from __future__ import annotations

import numpy as np

from workers.human.baseline import BaselineParams, LaneKeeperBaseline, drive_baseline
from workers.sim import get_layout, get_track


def test_lane_plan_keeps_right_and_passes_right_barricades_on_the_left() -> None:
    track = get_track("paper")
    layout = get_layout("paper17", track, None)
    ctl = LaneKeeperBaseline(track, layout, BaselineParams(change_distance_m=100.0))
    for o in layout.obstacles:
        aim = ctl.aim_track_position(o.station_m)
        assert aim == (-3.0 if o.lane == "right" else 3.0)
    assert ctl.aim_track_position(layout.obstacles[0].station_m - 250.0) == 3.0
    assert np.all(ctl.aim_v_kmh <= 92.0) and np.min(ctl.aim_v_kmh) > 50.0


def test_one_round_without_collision_labelled_synthetic() -> None:
    (drive,) = drive_baseline(rounds=1)
    assert drive.driver == "baseline" and drive.source == "synthetic"
    assert "end_reason" not in drive.meta and drive.meta["controller"] == "baseline"
    assert np.all(np.abs(drive["D_m"]) < 4.5)
    assert 80.0 < float(np.mean(drive["V_kmh"])) < 92.5
