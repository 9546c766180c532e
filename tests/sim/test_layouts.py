import itertools

import numpy as np
import pytest

from workers.sim import get_layout, get_track
from workers.sim.layouts import BARRICADE_WIDTH_M, LAYOUTS, SEEDED_LAYOUTS


def test_paper17():
    lay = get_layout("paper17", "paper")
    assert len(lay) == 17 and lay.count("right") == 9 and lay.count("left") == 8
    gaps = np.diff(lay.stations_m)
    assert gaps.min() >= 200  # room to change lanes and settle between barricades


@pytest.mark.parametrize("name", ["paper17", "alternating", "gaussian", "clusters"])
def test_each_barricade_blocks_its_lane_only(name):
    track = get_track("paper")
    lay = get_layout(name, track, 3)
    for o, poly in zip(lay.obstacles, lay.polygons, strict=True):
        ds = [track.project(*p)[1] for p in poly]
        lo, hi = min(ds), max(ds)
        # Across the whole lane but the last 0.3 m, never across the divider.
        if o.lane == "right":
            assert 0.0 < lo < 0.5 and 5.5 < hi < 6.0
        else:
            assert -6.0 < lo < -5.5 and -0.5 < hi < 0.0
        assert hi - lo == pytest.approx(BARRICADE_WIDTH_M, abs=0.05)


@pytest.mark.parametrize("name", SEEDED_LAYOUTS)
@pytest.mark.parametrize("track", ["paper", "gen314"])
def test_generators_are_seeded(name, track):
    a, b, c = (get_layout(name, track, s) for s in (7, 7, 8))
    assert np.array_equal(a.stations_m, b.stations_m)
    assert not np.array_equal(a.stations_m, c.stations_m) or name == "alternating"
    t = get_track(track)
    assert a.stations_m.min() >= 200 and a.stations_m.max() <= t.length_m - 100


def test_alternating_every_50_m():
    lay = get_layout("alternating", "gen314", 1)
    assert np.allclose(np.diff(lay.stations_m), 50.0)
    lanes = [o.lane for o in lay.obstacles]
    assert all(a != b for a, b in itertools.pairwise(lanes))


def test_gaussian_gaps_and_lanes():
    gaps, rights = [], []
    for seed in range(20):
        lay = get_layout("gaussian", "paper", seed)
        gaps += list(np.diff(lay.stations_m))
        rights += [o.lane == "right" for o in lay.obstacles]
    assert np.mean(gaps) == pytest.approx(100, abs=1.5)
    assert np.std(gaps) == pytest.approx(10, abs=1.5)
    assert np.mean(rights) == pytest.approx(0.5, abs=0.05)


def test_clusters_hold_two_to_four_in_one_lane():
    lay = get_layout("clusters", "paper", 2)
    sizes, current = [], 1
    for a, b in zip(lay.obstacles, lay.obstacles[1:], strict=False):
        if b.station_m - a.station_m < 20:
            assert a.lane == b.lane
            current += 1
        else:
            sizes.append(current)
            current = 1
    assert set(sizes) <= {2, 3, 4} and len(set(sizes)) == 3


def test_unknown_layout_names_the_choices():
    with pytest.raises(ValueError, match=", ".join(LAYOUTS)):
        get_layout("zigzag", "paper")
