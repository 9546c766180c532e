"""A made-up road with known bends, for tests that read the curvature ahead."""

from __future__ import annotations

from workers.sim.track import Arc, Straight, Track


def bends_road() -> Track:
    """Stations (m): straight 0-793, left 200 m 793-1107, straight -2297, left 60 m -2391,
    straight -3391, left 200 m -3810, right 300 m -3967, straight -4767, left 200 m."""
    return Track("test", [
        Straight(None), Arc(200, 90), Straight(None), Arc(60, 90), Straight(1000),
        Arc(200, 120), Arc(300, -30), Straight(800), Arc(200, 90),
    ])  # fmt: skip
