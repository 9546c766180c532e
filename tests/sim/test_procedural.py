"""Procedurally generated tracks (workers.sim.procedural): seeded, closed, never crossing
themselves, within their length and radius ranges, with room for every layout."""

from __future__ import annotations

import numpy as np
import pytest

from workers.sim import TRACKS, get_layout, get_track
from workers.sim.layouts import END_CLEAR_M, LAYOUTS, START_CLEAR_M
from workers.sim.procedural import (
    HELD_OUT_TRACKS,
    MAX_BEND_DEG,
    MAX_LENGTH_M,
    MAX_RADIUS_M,
    MIN_CLEARANCE_M,
    MIN_LENGTH_M,
    MIN_RADIUS_M,
    MIN_STRAIGHT_M,
    PROCEDURAL_TRACKS,
    START_STRAIGHT_MIN_M,
    TRAIN_TRACKS,
    generate,
    min_clearance_m,
)
from workers.sim.track import Arc, Straight, Track

from .drivers import keep_lane


def test_registered_like_the_named_tracks() -> None:
    assert tuple(f"proc-{k}" for k in range(10)) == PROCEDURAL_TRACKS
    assert set(PROCEDURAL_TRACKS) <= set(TRACKS) and TRACKS[:2] == ("paper", "gen314")
    assert not set(TRAIN_TRACKS) & set(HELD_OUT_TRACKS)
    assert set(TRAIN_TRACKS) | set(HELD_OUT_TRACKS) == set(PROCEDURAL_TRACKS)
    assert get_track("proc-3") is get_track("proc-3")  # cached like the others
    assert "held out" in get_track("proc-9").description


def test_same_seed_same_road_other_seed_other_road() -> None:
    a, b = generate(3), generate(3)
    assert a.pieces == b.pieces and np.array_equal(a.table, b.table)
    assert a.pieces == get_track("proc-3").pieces
    assert generate(4).pieces != a.pieces


@pytest.mark.parametrize("name", PROCEDURAL_TRACKS)
def test_closed_within_ranges_and_bends_both_ways(name: str) -> None:
    t = get_track(name)
    x, y, h = t.pose(t.length_m - 1e-9)  # the end of the lap is its start, heading east
    assert np.hypot(x, y) < 1e-6 and abs(np.angle(np.exp(1j * h))) < 1e-9
    assert MIN_LENGTH_M <= t.length_m <= MAX_LENGTH_M
    arcs = [p for p in t.pieces if isinstance(p, Arc)]
    assert all(MIN_RADIUS_M <= p.radius_m <= MAX_RADIUS_M for p in arcs)
    assert all(abs(p.angle_deg) <= MAX_BEND_DEG for p in arcs)
    assert any(p.angle_deg > 0 for p in arcs) and any(p.angle_deg < 0 for p in arcs)
    assert abs(abs(sum(p.angle_deg for p in arcs)) - 360.0) < 1e-9
    straights = [p.length_m for p in t.pieces if isinstance(p, Straight)]
    assert all(s is not None and s >= MIN_STRAIGHT_M for s in straights)
    assert isinstance(t.pieces[0], Straight) and t.pieces[0].length_m >= START_STRAIGHT_MIN_M


@pytest.mark.parametrize("name", PROCEDURAL_TRACKS)
def test_never_comes_back_near_itself(name: str) -> None:
    t = get_track(name)
    assert min_clearance_m(t, step_m=2.0) >= MIN_CLEARANCE_M - 0.5  # finer than the check's 5 m
    # The edges of a 12 m road: no segment of one edge crosses another part of the road.
    for d in (-6.0, 6.0):
        pts = t.sample(5.0, d)[:, :2]
        assert not _polyline_crosses_itself(pts)


def test_the_checks_find_a_road_that_comes_back_near_itself() -> None:
    # A stadium of 20 m bends: its two long straights run 50 m apart, centerline to centerline.
    stadium = Track("x", [Straight(1000), Arc(20, 90), Straight(None), Arc(20, 90),
                          Straight(None), Arc(20, 90), Straight(10), Arc(20, 90)])  # fmt: skip
    assert min_clearance_m(stadium) == pytest.approx(50.0, abs=0.1)
    assert min_clearance_m(get_track("paper")) >= MIN_CLEARANCE_M  # the named roads pass
    # The crossing test itself: a figure eight crosses, a circle does not.
    phi = np.linspace(0, 2 * np.pi, 400, endpoint=False) + 0.004  # no vertex on the crossing
    eight = 100.0 * np.column_stack([np.sin(phi), np.sin(phi) * np.cos(phi)])
    assert _polyline_crosses_itself(eight)
    assert not _polyline_crosses_itself(100.0 * np.column_stack([np.cos(phi), np.sin(phi)]))


def _polyline_crosses_itself(pts: np.ndarray) -> bool:
    """Whether two non-adjacent segments of the closed polyline intersect."""
    a, b = pts, np.roll(pts, -1, axis=0)
    n = len(pts)

    def orient(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
        cross = ((q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1])
                 - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0]))  # fmt: skip
        # Points of one straight are collinear up to rounding: that is no crossing (m²).
        return np.where(np.abs(cross) < 1e-6, 0.0, np.sign(cross))

    for i in range(n):
        o1 = orient(a[i], b[i], a)
        o2 = orient(a[i], b[i], b)
        o3 = orient(a, b, a[i])
        o4 = orient(a, b, b[i])
        hit = (o1 * o2 < 0) & (o3 * o4 < 0)
        hit[[(i - 1) % n, i, (i + 1) % n]] = False
        if hit.any():
            return True
    return False


@pytest.mark.parametrize("layout", [name for name in LAYOUTS if name != "none"])
def test_every_layout_places_barricades_on_every_procedural_track(layout: str) -> None:
    for name in PROCEDURAL_TRACKS:
        t = get_track(name)
        lay = get_layout(layout, name, 5)
        assert len(lay) >= 10 and lay.count("right") and lay.count("left"), (name, layout)
        assert lay.stations_m.min() >= 0.9 * START_CLEAR_M * min(1.0, t.length_m / 4700)
        assert lay.stations_m.max() <= t.length_m - 0.9 * END_CLEAR_M
        # The first barricade stands on the start straight, the car settled when it meets it.
        assert lay.stations_m.min() < t.pieces[0].length_m  # type: ignore[union-attr]
        # Squared to the road across its own lane: the road is not near another part there.
        for o, poly in zip(lay.obstacles, lay.polygons, strict=True):
            ds = [t.project(*p)[1] for p in poly]
            assert (min(ds) > 0) == (o.lane == "right") and max(abs(v) for v in ds) < 6.0


def _drive(env: object, track: Track, steps: int, options: dict) -> dict:
    """Lane keeping with curvature feed-forward; returns the last info."""
    _obs, info = env.reset(seed=0, options=options)  # type: ignore[attr-defined]
    for _ in range(steps):
        acts = keep_lane(info, torque=0.2, curvature=track.curvature(info["s"]))
        _obs, _r, term, trunc, info = env.step(acts)  # type: ignore[attr-defined]
        assert not (term.any() or trunc.any()), info["end_reason"]
    return info


def test_a_lane_keeping_car_drives_every_bend_of_a_procedural_track() -> None:
    from workers.sim import BatchedDrivingEnv

    t = get_track("proc-8")
    starts = np.array([t.table[i, 1] - 50.0 for i, p in enumerate(t.pieces)
                       if isinstance(p, Arc)])  # fmt: skip
    env = BatchedDrivingEnv(len(starts), track="proc-8", layout="none", autoreset_mode="disabled")
    info = _drive(env, t, 150, {"station_m": starts, "speed_kmh": 60.0})
    travelled = (info["s"] - starts) % t.length_m
    assert np.all(travelled > 150.0)  # through the whole bend or a good part of it


def test_the_evaluation_env_drives_a_held_out_procedural_track() -> None:
    from workers.pipeline.evaluation import evaluation_env

    env = evaluation_env("proc-9", "gaussian", 0, 1, lookahead_features=True)
    _obs, _ = env.reset(seed=0)
    assert _obs.shape == (1, 317)
    # From the start line up to just before the first barricade (right lane is 3 m).
    first = get_layout("gaussian", "proc-9", 0).stations_m.min()
    info = _drive(env, get_track("proc-9"), 60, {"speed_kmh": 40.0})
    assert 0.0 < info["s"][0] < first


def test_the_service_lists_them_and_serves_their_geometry() -> None:
    """What the drive page and the 3D view ask for (GET /api/tracks, .../geometry)."""
    import json

    from backend.routes.tracks import geometry, list_tracks

    listed = {t.name: t.length_m for t in list_tracks()}
    assert all(listed[n] == get_track(n).length_m for n in PROCEDURAL_TRACKS)
    g = json.loads(geometry("proc-8", layout="clusters", layout_seed=1).body)
    assert g["track"] == "proc-8" and g["length_m"] == get_track("proc-8").length_m
    assert len(g["obstacles"]) == len(get_layout("clusters", "proc-8", 1))
