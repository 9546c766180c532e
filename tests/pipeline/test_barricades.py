"""Per-barricade outcomes on synthetic traces whose answers are known (no policy, no sim
stepping): the car's path is laid along the paper road's centreline of a lane."""

from __future__ import annotations

import numpy as np
import pytest

import workers.sim as sim
from workers.pipeline.barricades import (
    CURVATURE_BEFORE_M,
    PASS_MARGIN_M,
    barricade_outcomes,
    by_curvature,
    counts,
    local_curvature,
    outcomes,
)
from workers.sim.layouts import LEFT, RIGHT, Layout, Obstacle

STEP_M = 2.0  # 72 km/h at 10 Hz
SPEED_KMH = 72.0


@pytest.fixture(scope="module")
def layout() -> Layout:
    # 300 m and 600 m on the first straight; 900 m inside the 300 m arc (743-1057 m).
    track = sim.get_track("paper")
    return Layout("test", None, track, [Obstacle(300.0, RIGHT), Obstacle(600.0, LEFT),
                                        Obstacle(900.0, RIGHT)])  # fmt: skip


def _attempt(layout: Layout, start: float, end: float, d: float = 3.0) -> dict[str, np.ndarray]:
    """Steps every STEP_M from one step after `start` to `end` (both with laps), in lane d;
    the last step sits exactly at `end`."""
    s = np.arange(start + STEP_M, end, STEP_M)
    s = np.append(s[s < end - 1e-9], end)
    poses = np.array([layout.track.pose(float(x), d) for x in s])
    return {
        "s": s, "x": poses[:, 0], "y": poses[:, 1], "V": np.full(s.size, SPEED_KMH),
        "station_in_lap": np.mod(s, layout.track.length_m), "D": np.full(s.size, d),
    }  # fmt: skip


def _trace(*attempts: dict[str, np.ndarray]) -> tuple[dict[str, np.ndarray], np.ndarray]:
    keys = attempts[0].keys()
    trace = {k: np.concatenate([a[k] for a in attempts]) for k in keys}
    ids = np.concatenate([np.full(a["s"].size, i) for i, a in enumerate(attempts)])
    return trace, ids


def test_a_clean_round_passes_every_barricade_once(layout: Layout) -> None:
    L = layout.track.length_m
    trace, ids = _trace(_attempt(layout, 0.0, L - 1.0))
    rows = barricade_outcomes(trace, ids, ["rounds_completed"], layout, starts_m=[0.0])
    assert [r["index"] for r in rows] == [0, 1, 2]
    assert all(r["passed"] and not r["hit"] for r in rows)
    assert counts(rows) == {"barricades_total": 3, "barricades_passed": 3, "barricades_hit": 0}
    assert [r["speed_kmh"] for r in rows] == pytest.approx([SPEED_KMH] * 3)
    assert {r["round"] for r in rows} == {0}


def test_a_collision_is_the_hit_of_the_barricade_where_the_car_stopped(layout: Layout) -> None:
    # Stopped 2.75 m before the left-lane barricade at 600 m, in the left lane.
    trace, ids = _trace(_attempt(layout, 0.0, 600.0 - PASS_MARGIN_M, d=-3.0))
    trace["V"][-1] = 0.0  # the car stops where it hit; the speed it came in at is before
    rows = barricade_outcomes(trace, ids, ["collision"], layout, starts_m=[0.0])
    assert [(r["index"], r["passed"], r["hit"]) for r in rows] == [(0, True, False),
                                                                   (1, False, True)]  # fmt: skip
    assert rows[1]["speed_kmh"] == pytest.approx(SPEED_KMH)
    assert rows[1]["track_position_m"] == -3.0 and rows[1]["station_m"] == 600.0


def test_a_crash_then_a_new_attempt_counts_per_round(layout: Layout) -> None:
    L = layout.track.length_m
    first = _attempt(layout, 0.0, 900.0 - PASS_MARGIN_M)  # hits the third one
    second = _attempt(layout, 0.0, 2 * L - 1.0)  # then two clean rounds
    trace, ids = _trace(first, second)
    rows = barricade_outcomes(trace, ids, ["collision", "rounds_completed"], layout,
                              starts_m=[0.0, 0.0])  # fmt: skip
    c = counts(rows)
    assert c == {"barricades_total": 3 + 6, "barricades_passed": 2 + 6, "barricades_hit": 1}
    assert [r["round"] for r in rows] == [0, 0, 0, 1, 1, 1, 2, 2, 2]
    assert [r["attempt"] for r in rows] == [0] * 3 + [1] * 6
    hit = [r for r in rows if r["hit"]]
    assert len(hit) == 1 and hit[0]["index"] == 2 and hit[0]["round"] == 0


def test_an_other_end_just_before_a_barricade_reached_it_but_neither_passed_nor_hit(
    layout: Layout,
) -> None:
    trace, ids = _trace(_attempt(layout, 0.0, 590.0, d=-5.0))  # off the road 10 m before
    rows = barricade_outcomes(trace, ids, ["off_road"], layout, starts_m=[0.0])
    assert [(r["index"], r["passed"], r["hit"]) for r in rows] == [(0, True, False),
                                                                   (1, False, False)]  # fmt: skip
    # Far before the next barricade: that one was never reached.
    trace, ids = _trace(_attempt(layout, 0.0, 450.0))
    rows = barricade_outcomes(trace, ids, ["too_slow"], layout, starts_m=[0.0])
    assert counts(rows)["barricades_total"] == 1


def test_an_attempt_that_ends_early_leaves_the_rest_of_its_round_unreached(
    layout: Layout,
) -> None:
    L = layout.track.length_m
    # Off the road in the 300 m arc after passing two: 2 of 2 met, but 2 of 3 of the road.
    first = _attempt(layout, 0.0, 800.0, d=-5.0)
    second = _attempt(layout, 0.0, L - 1.0)  # then a clean round
    third = _attempt(layout, 0.0, 600.0 - PASS_MARGIN_M, d=-3.0)  # hits #1, misses #2
    trace, ids = _trace(first, second, third)
    trace["V"][ids == 0] = np.linspace(60.0, 95.0, int((ids == 0).sum()))
    reasons = ["off_road", "rounds_completed", "collision"]
    rows, ends = outcomes(trace, ids, reasons, layout, starts_m=[0.0, 0.0, 0.0])
    assert [(a["reason"], a["barricades_ahead"]) for a in ends] == [
        ("off_road", 1), ("rounds_completed", 0), ("collision", 1)
    ]  # fmt: skip
    assert ends[0]["station_m"] == pytest.approx(800.0)
    assert ends[0]["curvature_1pm"] == pytest.approx(1 / 300.0)  # inside the arc
    assert ends[0]["speed_kmh"] == pytest.approx(95.0)
    assert ends[1]["station_m"] == pytest.approx(L - 1.0)
    c = counts(rows, ends)
    assert c["barricades_total"] == 2 + 3 + 2 and c["barricades_passed"] == 2 + 3 + 1
    assert c["barricades_missed"] == 2
    assert c["barricades_passed_of_road"] == pytest.approx(6 / 9)
    # Ending beside a barricade (its centre not yet past) met it; none is lost either way.
    for end, met in ((600.0 + 1.0, 2), (600.0 - 30.0, 1)):
        one, one_ids = _trace(_attempt(layout, 0.0, end, d=-5.0))
        c = counts(*outcomes(one, one_ids, ["off_road"], layout, starts_m=[0.0]))
        assert c["barricades_total"] == met and c["barricades_total"] + c["barricades_missed"] == 3
    # A road without barricades: the ends are still told, the share is None.
    empty = Layout("none", None, layout.track, [])
    ends = outcomes(trace, ids, reasons, empty, starts_m=[0.0, 0.0, 0.0])[1]
    assert [a["barricades_ahead"] for a in ends] == [0, 0, 0]
    assert counts([], ends)["barricades_passed_of_road"] is None


def test_a_random_start_meets_the_barricades_in_driving_order_across_the_line(
    layout: Layout,
) -> None:
    L = layout.track.length_m
    trace, ids = _trace(_attempt(layout, 700.0, 700.0 + L - 1.0))
    rows = barricade_outcomes(trace, ids, ["rounds_completed"], layout, starts_m=[700.0])
    assert [r["index"] for r in rows] == [2, 0, 1]
    assert all(r["passed"] for r in rows) and {r["round"] for r in rows} == {0}
    # Without the start given, it is estimated one step before the first one: same answer.
    assert barricade_outcomes(trace, ids, ["rounds_completed"], layout) == rows


def test_local_curvature_is_the_sharpest_bend_just_before_or_at_the_barricade() -> None:
    track = sim.get_track("paper")  # straight to 743 m, then an arc of 300 m radius
    assert local_curvature(track, 900.0) == pytest.approx(1 / 300)
    assert local_curvature(track, 400.0) == 0.0
    # A barricade on the straight 40 m past the arc's end still counts as in the curve...
    assert local_curvature(track, 1057.4 + CURVATURE_BEFORE_M - 10.0) == pytest.approx(1 / 300)
    # ...and one 60 m before the arc does not.
    assert local_curvature(track, 743.2 - 60.0) == 0.0


def test_hits_by_curvature_bins(layout: Layout) -> None:
    L = layout.track.length_m
    trace, ids = _trace(_attempt(layout, 0.0, 900.0 - PASS_MARGIN_M),
                        _attempt(layout, 0.0, L - 1.0))  # fmt: skip
    rows = barricade_outcomes(trace, ids, ["collision", "rounds_completed"], layout,
                              starts_m=[0.0, 0.0])  # fmt: skip
    bins = by_curvature(rows, [0.0, 0.001, 0.01])
    assert [(b["encounters"], b["hits"]) for b in bins] == [(4, 0), (2, 1)]
    assert bins[1]["hit_rate"] == 0.5


def test_the_curvature_plot_is_written(layout: Layout, tmp_path) -> None:
    from workers.pipeline.plots import barricades_curvature_png

    trace, ids = _trace(_attempt(layout, 0.0, 900.0 - PASS_MARGIN_M), _attempt(layout, 0.0, 800.0))
    reasons = ["collision", "off_road"]
    rows, ends = outcomes(trace, ids, reasons, layout, starts_m=[0.0, 0.0])
    out = barricades_curvature_png(rows, tmp_path / "k.png", title="synthetic", attempts=ends)
    assert out.is_file() and out.stat().st_size > 5000
