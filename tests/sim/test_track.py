import numpy as np
import pytest

from workers.sim import TRACKS, get_track
from workers.sim.track import Arc, Straight, Track


def test_paper_track_matches_the_paper():
    t = get_track("paper")
    assert abs(t.length_m - 4700) / 4700 < 0.02
    radii = t.radii()
    assert all(150 <= r <= 800 for r, _ in radii)
    assert any(a > 0 for _, a in radii) and any(a < 0 for _, a in radii)


def test_generalization_track_is_curvier():
    t = get_track("gen314")
    assert abs(t.length_m - 3140) / 3140 < 0.02
    assert sum(r <= 120 for r, _ in t.radii()) >= 2
    assert np.mean(np.abs(t.curvature(np.arange(0, t.length_m)))) > np.mean(
        np.abs(get_track("paper").curvature(np.arange(0, 4600)))
    )


@pytest.mark.parametrize("name", TRACKS)
def test_centerline_closes_and_is_smooth(name):
    t = get_track(name)
    pts = t.sample(0.5)
    steps = np.hypot(*np.diff(np.vstack([pts, pts[:1]])[:, :2], axis=0).T)
    assert np.allclose(steps[:-1], 0.5, atol=1e-6)
    dh = np.diff(np.unwrap(np.concatenate([pts[:, 2], pts[:1, 2] + 2 * np.pi])))
    assert np.max(np.abs(dh)) < 0.5 / 80  # no heading jump anywhere, the seam included


@pytest.mark.parametrize("name", TRACKS)
def test_projection_inverts_pose_everywhere(name):
    t = get_track(name)
    rng = np.random.default_rng(0)
    for s, d in zip(rng.uniform(0, t.length_m, 2000), rng.uniform(-6, 6, 2000), strict=True):
        x, y, h = t.pose(s, d)
        s2, d2, h2 = t.project(x, y)
        assert abs(s2 - s) < 1e-6 and abs(d2 - d) < 1e-6
        assert abs(np.angle(np.exp(1j * (h2 - h)))) < 1e-9


def test_projection_across_the_lap_seam():
    t = get_track("paper")
    for s in (t.length_m - 0.3, 0.0, 0.3):
        for d in (-5.0, 3.0):
            x, y, _ = t.pose(s, d)
            s2, d2, _ = t.project(x, y)
            assert abs(np.angle(np.exp(1j * 2 * np.pi * (s2 - s) / t.length_m))) < 1e-8
            assert abs(d2 - d) < 1e-9
            assert 0.0 <= s2 < t.length_m


def test_signs_right_lane_positive_in_a_left_bend():
    t = get_track("paper")
    arc_start = t.table[1, 1]  # the first arc bends left (+60°)
    x, y, h = t.pose(arc_start + 50, 0.0)
    # A point 3 m to the right of the driving direction.
    _, d, _ = t.project(x + 3 * np.sin(h), y - 3 * np.cos(h))
    assert d == pytest.approx(3.0)


def test_a_track_that_cannot_close_is_refused():
    with pytest.raises(ValueError, match="360"):
        Track("bad", [Straight(None), Arc(200, 90), Straight(None)])
    with pytest.raises(ValueError, match="unknown track 'nope'; choose one of: paper, gen314"):
        get_track("nope")
