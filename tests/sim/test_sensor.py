import numpy as np
import pytest

from workers.sim import DrivingEnv, get_layout, get_track
from workers.sim.core import SimCore
from workers.sim.sensor import NUM_RAYS, RANGE_M, RAY_OFFSETS_RAD, SensorGeometry, cast_rays

TOL_M = 0.01


def rays_at(track, layout, s, d, rel=0.0):
    geo = SensorGeometry.build(track, layout)
    x, y, h = track.pose(s, d)
    out = np.zeros(NUM_RAYS)
    cast_rays(x, y, h + rel, geo.segments, geo.arcs, np.cos(RAY_OFFSETS_RAD),
              np.sin(RAY_OFFSETS_RAD), RANGE_M, out)  # fmt: skip
    return out


def ray_index(deg):
    return round(deg / 1.25) % NUM_RAYS


def test_sideways_rays_on_a_straight_read_distances_to_both_edges():
    t = get_track("paper")
    for d in (-4.0, 0.0, 2.5, 5.0):
        out = rays_at(t, None, 100.0, d)
        assert out[ray_index(90)] == pytest.approx(6 + d, abs=TOL_M)  # left edge at D = -6
        assert out[ray_index(270)] == pytest.approx(6 - d, abs=TOL_M)
        # 45° to the right: the edge is (6 - d) away across, so sqrt(2) times that along.
        assert out[ray_index(315)] == pytest.approx(np.sqrt(2) * (6 - d), abs=TOL_M)


def test_rays_in_a_curve_match_circle_geometry():
    t = get_track("paper")
    row = t.table[1]  # left bend of radius 300 m
    radius = row[9]
    s = row[1] + 0.5 * row[2]
    for d in (-3.0, 3.0):
        out = rays_at(t, None, s, d)
        r0 = radius + d  # the car's distance from the bend's center
        # Straight ahead the ray is a chord that meets the outer edge (radius R + 6).
        assert out[0] == pytest.approx(np.sqrt((radius + 6) ** 2 - r0**2), abs=TOL_M)
        assert out[ray_index(270)] == pytest.approx(6 - d, abs=TOL_M)  # radially outward
        assert out[ray_index(90)] == pytest.approx(6 + d, abs=TOL_M)  # inward, inner edge


def test_ray_ahead_hits_the_barricade_face():
    t, lay = get_track("paper"), get_layout("paper17", "paper")
    out = rays_at(t, lay, 200.0, 3.0)
    assert out[0] == pytest.approx(300.0 - 0.5 - 200.0, abs=TOL_M)
    out_left = rays_at(t, lay, 200.0, -3.0)
    assert out_left[0] > 100.5  # the left lane is free there


def test_agrees_with_the_pymunk_reference():
    fast = SimCore(1, sensor="analytic")
    ref = SimCore(1, sensor="pymunk")
    rng = np.random.default_rng(1)
    from workers.sim.core import StartState

    diffs = []
    for _ in range(25):
        start = StartState(
            np.array([rng.uniform(0, fast.track.length_m)]), np.array([rng.uniform(-5, 5)]),
            np.array([50.0]), np.array([rng.uniform(-0.5, 0.5)]),
        )  # fmt: skip
        try:
            fast.reset(np.array([0]), start, rng)
        except ValueError:
            continue  # inside a barricade
        ref.reset(np.array([0]), start, rng)
        diffs.append(np.abs(fast.rays[0] - ref.rays[0]) * RANGE_M)
    diffs = np.concatenate(diffs)
    # The reference's edges are 1 m polylines: equal to 1 cm except at grazing angles.
    assert np.quantile(diffs, 0.99) < TOL_M


def test_every_ray_reads_minus_one_off_road():
    env = DrivingEnv(layout="none")
    env.reset(seed=0, options={"track_position_m": 5.0, "speed_kmh": 60})
    for _ in range(30):
        obs, _, term, _, info = env.step([-1.0, 0.0])
        if term:
            break
    assert info["end_reason"] == "off_road"
    assert np.all(obs[22:] == -1.0)


def _joint_cases():
    from workers.sim.track import P_S0

    for name in ("paper", "gen314"):
        t = get_track(name)
        for s0 in t.table[:, P_S0]:
            yield name, t, float(s0)


def test_rays_at_every_piece_joint_of_both_tracks_see_both_edges():
    """A car exactly at a joint of two pieces: the perpendicular rays meet each edge at the
    shared point of the two pieces' edge primitives (the reported bug: 300 m or the far
    edge there, rejected by both pieces by a rounding hair)."""
    bad = []
    for name, t, s0 in _joint_cases():
        geo = SensorGeometry.build(t, None)
        for d in (-3.0, 0.0, 3.0):
            x, y, h = t.pose(s0, d)
            out = np.zeros(NUM_RAYS)
            cast_rays(x, y, h, geo.segments, geo.arcs, np.cos(RAY_OFFSETS_RAD),
                      np.sin(RAY_OFFSETS_RAD), RANGE_M, out)  # fmt: skip
            right, left = out[ray_index(270)], out[ray_index(90)]
            if abs(right - (6 - d)) > TOL_M or abs(left - (6 + d)) > TOL_M:
                bad.append(f"{name} s={s0:.1f} D={d}: right {right:.2f}, left {left:.2f}")
    assert not bad, "\n".join(bad)


def test_rays_aimed_at_every_joint_point_of_an_edge_stop_there():
    """From 15 m before a joint, a ray aimed exactly at the joint's point on the right edge
    cannot pass through the edge there: it reads at most the distance to that point."""
    bad = []
    k = ray_index(330)  # 30° to the right of the heading
    for name, t, s0 in _joint_cases():
        geo = SensorGeometry.build(t, None)
        jx, jy, _ = t.pose(s0, 6.0)
        x, y, _ = t.pose(s0 - 15.0, 3.0)
        aim = np.arctan2(jy - y, jx - x)
        out = np.zeros(NUM_RAYS)
        cast_rays(x, y, aim - RAY_OFFSETS_RAD[k], geo.segments, geo.arcs,
                  np.cos(RAY_OFFSETS_RAD), np.sin(RAY_OFFSETS_RAD), RANGE_M, out)  # fmt: skip
        dist = float(np.hypot(jx - x, jy - y))
        if out[k] > dist + 1e-6:
            bad.append(f"{name} s={s0:.1f}: {out[k]:.3f} m, the joint is {dist:.3f} m away")
    assert not bad, "\n".join(bad)


def test_a_longer_sensor_range_sees_a_barricade_the_paper_range_does_not() -> None:
    """The field-of-view test (paper Fig 11) needs rays and obstacle distances beyond 300 m."""
    from workers.sim.core import SimCore, StartState
    from workers.sim.observation import OBS_SIZE

    short = SimCore(1, sensor_range_m=RANGE_M)
    long = SimCore(1, sensor_range_m=2 * RANGE_M)
    first = float(np.min(short.layout.stations_m[short.layout.track_positions_m > 0]))
    station = first - 450.0  # between the two ranges from the first right-lane barricade
    start = StartState(np.array([station]), np.array([3.0]), np.array([60.0]), np.zeros(1))
    for core in (short, long):
        core.reset(np.array([0]), start, np.random.default_rng(0))
    front_r = OBS_SIZE - 4  # o[7]: distance to the next right-lane barricade / range
    assert short.obs[0, front_r] == 1.0  # nothing within 300 m
    assert long.obs[0, front_r] * 2 * RANGE_M == pytest.approx(450.0, abs=2.0)
    seen = short.rays[0] < 1.0  # rays that hit something within 300 m read the same metres
    assert seen.any()
    np.testing.assert_allclose(long.rays[0][seen] * 2 * RANGE_M, short.rays[0][seen] * RANGE_M)
    with pytest.raises(ValueError, match="sensor_range_m"):
        SimCore(1, sensor_range_m=5.0)
