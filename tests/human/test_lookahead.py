"""The synthetic participant with a limited look-ahead (`lookahead_m`)."""

from __future__ import annotations

import numpy as np
import pytest

from workers.errors import UserError
from workers.human.plan import plan_session
from workers.human.profiles import STEADY
from workers.sim import get_layout, get_track
from workers.sim.layouts import RIGHT, Layout, Obstacle

BARRICADE_M = 1500.0  # any station well past the start (the plan's first round)
SIGHT_M = 60.0  # shorter than STEADY's usual lane-change distance (120 m)


def _plan(layout: Layout, lookahead_m: float | None, rounds: int = 1, seed: int = 3):
    return plan_session(layout.track, layout, STEADY, rounds, np.random.default_rng(seed),
                        lookahead_m)  # fmt: skip


def test_none_is_the_whole_layout_as_before() -> None:
    t = get_track("paper")
    lay = get_layout("paper17", t)
    a = plan_session(t, lay, STEADY, 2, np.random.default_rng(4))
    b = _plan(lay, None, rounds=2, seed=4)
    np.testing.assert_array_equal(a.speed_kmh, b.speed_kmh)
    np.testing.assert_array_equal(a.track_position_m, b.track_position_m)
    assert a.lane_changes == b.lane_changes
    # A sight longer than the whole session is the same plan by the limited-sight code path.
    c = _plan(lay, 2.5 * t.length_m, rounds=2, seed=4)
    np.testing.assert_allclose(c.speed_kmh, a.speed_kmh, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(c.track_position_m, a.track_position_m)


def test_a_barricade_beyond_the_sight_changes_nothing_until_it_is_in_range() -> None:
    t = get_track("paper")
    empty = Layout("none", None, t, [])
    one = Layout("one", None, t, [Obstacle(BARRICADE_M, RIGHT)])
    grid = _plan(empty, None).stations_m
    before = grid < BARRICADE_M - SIGHT_M
    free_full, free_near = _plan(empty, None), _plan(empty, SIGHT_M)
    full, near = _plan(one, None), _plan(one, SIGHT_M)
    # Knowing the whole layout, the participant starts changing lanes (and slowing) earlier.
    assert full.lane_changes[0][0] < BARRICADE_M - SIGHT_M
    assert np.any(full.track_position_m[before] != free_full.track_position_m[before])
    # With a short sight the plan is that of an empty road until the barricade is in sight...
    np.testing.assert_array_equal(near.track_position_m[before], free_near.track_position_m[before])
    np.testing.assert_array_equal(near.speed_kmh[before], free_near.speed_kmh[before])
    # ...and then it still avoids it: into the left lane before the barricade, back after.
    start, end, to = near.lane_changes[0]
    assert BARRICADE_M - SIGHT_M <= start < end < BARRICADE_M and to < 0
    at = int(BARRICADE_M - 10.0)
    assert near.track_position_m[at] < -2.0
    # A squeezed manoeuvre is taken slower than the same road's plan without the barricade.
    assert near.speed_kmh[at] < free_near.speed_kmh[at] - 5.0


def test_a_curve_beyond_the_sight_does_not_slow_the_plan_yet() -> None:
    t = get_track("paper")
    empty = Layout("none", None, t, [])
    full, near = _plan(empty, None), _plan(empty, SIGHT_M)
    curv = np.abs(t.curvature(full.stations_m))
    # The sharpest bend (180 m radius) is taken below cruise speed.
    bend = float(full.stations_m[np.argmax(curv >= curv.max() - 1e-12)])
    # Full knowledge brakes for it well before it; a short sight, not yet.
    early = (full.stations_m > bend - 400.0) & (full.stations_m < bend - 2 * SIGHT_M)
    assert np.any(full.speed_kmh[early] < near.speed_kmh[early] - 1.0)
    assert np.all(near.speed_kmh >= full.speed_kmh - 1e-9)  # less known: never slower here


def test_bad_lookahead_is_refused() -> None:
    lay = get_layout("paper17", "paper")
    for bad in (0.0, 5.0, -10.0, float("nan"), float("inf")):
        with pytest.raises(UserError, match="lookahead_m"):
            _plan(lay, bad)


def test_cli_demos_synth_takes_the_lookahead(tmp_path, capsys) -> None:
    from workers.cli.main import main

    assert main(["demos", "synth", "--out", str(tmp_path), "--lookahead-m", "5"]) == 2
    assert "lookahead_m must be at least" in capsys.readouterr().err


@pytest.mark.slow
def test_a_session_with_a_limited_sight_is_labelled_and_completes() -> None:
    from workers.human.synth import record_session

    drives = record_session(STEADY, "gen314", "gaussian", layout_seed=1, practice_rounds=0,
                            rounds=1, seed=2, lookahead_m=150.0)  # fmt: skip
    assert [d.meta.get("lookahead_m") for d in drives] == ["150"]
    assert "end_reason" not in drives[0].meta  # passed every barricade of the round
