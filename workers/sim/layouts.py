"""Obstacle layouts: barricades that each block one lane, as data on any track.

`paper17` is the paper's default (17 barricades, 9 right, 8 left). The generators
(`alternating`, `gaussian`, `clusters`) are the paper's generalization distributions and
are seeded, so a (track, layout, seed) triple names one exact road.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cache

import numpy as np

from workers.errors import UserError
from workers.sim.track import LEFT_LANE_CENTER_M, RIGHT_LANE_CENTER_M, Track

BARRICADE_LENGTH_M = 1.0  # along the road
BARRICADE_WIDTH_M = 5.4  # across the road: leaves 0.3 m each side of a 6 m lane, too little to pass
START_CLEAR_M = 200.0  # no obstacle in the first metres after the start line
END_CLEAR_M = 100.0  # nor just before it, so every round starts and ends on a free road
CLUSTER_SPACING_M = 8.0  # center to center of barricades inside one cluster

RIGHT, LEFT = "right", "left"

# The paper's road with 17 barricades. Same-lane neighbours are >= 240 m apart and
# opposite-lane ones >= 230 m, so a driver has room to change lanes and settle between them.
_PAPER17: tuple[tuple[float, str], ...] = (
    (300.0, RIGHT),
    (560.0, RIGHT),
    (800.0, LEFT),
    (1060.0, RIGHT),
    (1300.0, LEFT),
    (1530.0, RIGHT),
    (1800.0, LEFT),
    (2050.0, RIGHT),
    (2300.0, LEFT),
    (2560.0, RIGHT),
    (2800.0, LEFT),
    (3050.0, RIGHT),
    (3300.0, LEFT),
    (3560.0, RIGHT),
    (3800.0, LEFT),
    (4080.0, RIGHT),
    (4350.0, LEFT),
)


@dataclass(frozen=True)
class Obstacle:
    station_m: float
    lane: str  # "right" or "left"

    @property
    def track_position_m(self) -> float:
        return RIGHT_LANE_CENTER_M if self.lane == RIGHT else LEFT_LANE_CENTER_M


@dataclass
class Layout:
    """Obstacles on one track, with their polygons (metres) for physics and the sensor."""

    name: str
    seed: int | None
    track: Track
    obstacles: list[Obstacle]

    def __post_init__(self) -> None:
        self.obstacles = sorted(self.obstacles, key=lambda o: o.station_m)
        n = len(self.obstacles)
        self.stations_m = np.array([o.station_m for o in self.obstacles], dtype=np.float64)
        self.track_positions_m = np.array(
            [o.track_position_m for o in self.obstacles], dtype=np.float64
        )
        self.polygons = np.zeros((n, 4, 2))
        for i, o in enumerate(self.obstacles):
            self.polygons[i] = barricade_polygon(self.track, o.station_m, o.track_position_m)
        self.centers = self.polygons.mean(axis=1) if n else np.zeros((0, 2))

    def __len__(self) -> int:
        return len(self.obstacles)

    def count(self, lane: str) -> int:
        return sum(o.lane == lane for o in self.obstacles)


def barricade_polygon(track: Track, station_m: float, track_position_m: float) -> np.ndarray:
    """Corners (4, 2), counter-clockwise, of a barricade squared to the road at its station."""
    x, y, h = track.pose(station_m, track_position_m)
    tx, ty = np.cos(h), np.sin(h)
    rx, ry = np.sin(h), -np.cos(h)  # right normal
    hl, hw = BARRICADE_LENGTH_M / 2, BARRICADE_WIDTH_M / 2
    corners = [(-hl, hw), (hl, hw), (hl, -hw), (-hl, -hw)]  # (along, right)
    pts = np.array([(x + a * tx + r * rx, y + a * ty + r * ry) for a, r in corners])
    return pts[::-1] if _signed_area(pts) < 0 else pts


def _signed_area(pts: np.ndarray) -> float:
    x, y = pts[:, 0], pts[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _usable(track: Track) -> tuple[float, float]:
    return START_CLEAR_M, track.length_m - END_CLEAR_M


def _paper17(track: Track, rng: np.random.Generator) -> list[Obstacle]:
    from workers.sim.tracks import get_track

    # On another track the same pattern is stretched to its length.
    scale = 1.0 if track.name == "paper" else track.length_m / get_track("paper").length_m
    return [Obstacle(s * scale, lane) for s, lane in _PAPER17]


def _alternating(track: Track, rng: np.random.Generator) -> list[Obstacle]:
    first, last = _usable(track)
    lanes = (RIGHT, LEFT) if rng.random() < 0.5 else (LEFT, RIGHT)
    stations = np.arange(first, last, 50.0)
    return [Obstacle(float(s), lanes[i % 2]) for i, s in enumerate(stations)]


def _gaussian(track: Track, rng: np.random.Generator) -> list[Obstacle]:
    first, last = _usable(track)
    out, s = [], first
    while s < last:
        out.append(Obstacle(s, RIGHT if rng.random() < 0.5 else LEFT))
        s += max(float(rng.normal(100.0, 10.0)), 20.0)
    return out


def _clusters(track: Track, rng: np.random.Generator) -> list[Obstacle]:
    first, last = _usable(track)
    out, s = [], first
    while s < last:
        lane = RIGHT if rng.random() < 0.5 else LEFT
        size = int(rng.integers(2, 5))  # 2, 3 or 4 barricades, discrete uniform
        if s + (size - 1) * CLUSTER_SPACING_M >= last:
            break  # only whole clusters
        out.extend(Obstacle(s + k * CLUSTER_SPACING_M, lane) for k in range(size))
        s += (size - 1) * CLUSTER_SPACING_M + max(float(rng.normal(100.0, 10.0)), 20.0)
    return out


def _none(track: Track, rng: np.random.Generator) -> list[Obstacle]:
    return []


_GENERATORS: dict[str, Callable[[Track, np.random.Generator], list[Obstacle]]] = {
    "paper17": _paper17,
    "alternating": _alternating,
    "gaussian": _gaussian,
    "clusters": _clusters,
    "none": _none,
}
LAYOUTS: tuple[str, ...] = tuple(_GENERATORS)
SEEDED_LAYOUTS: tuple[str, ...] = ("alternating", "gaussian", "clusters")


@cache
def _build_layout(name: str, track_name: str, seed: int | None) -> Layout:
    from workers.sim.tracks import get_track

    track = get_track(track_name)
    rng = np.random.default_rng(seed if seed is not None else 0)
    return Layout(name, seed, track, _GENERATORS[name](track, rng))


def get_layout(name: str, track: Track | str, seed: int | None = None) -> Layout:
    """The named layout on a track; generators use `seed` (default 0)."""
    if name not in _GENERATORS:
        raise UserError(f"unknown layout {name!r}; choose one of: {', '.join(LAYOUTS)}")
    track_name = track if isinstance(track, str) else track.name
    if name not in SEEDED_LAYOUTS:
        seed = None
    return _build_layout(name, track_name, seed)
