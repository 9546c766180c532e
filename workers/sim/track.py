"""Track geometry as data: a closed centerline of straights and arcs, two 6 m lanes.

A track is a list of pieces laid end to end from the origin, heading east. Projection of a
point to (station s, signed track position D, heading relative to the road) is exact for
both piece kinds, and stations wrap at the lap seam.

Sign conventions: D > 0 is the right lane (seen in the driving direction); headings are
world angles in radians, counter-clockwise from +x; an arc with positive angle bends left.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

LANE_WIDTH_M = 6.0
HALF_ROAD_M = LANE_WIDTH_M  # right edge at D = +6 m, left edge at D = -6 m
RIGHT_LANE_CENTER_M = LANE_WIDTH_M / 2
LEFT_LANE_CENTER_M = -LANE_WIDTH_M / 2

KIND_STRAIGHT = 0
KIND_ARC = 1

# Piece table columns (float64): kind, s0, length, x0, y0, h0, curvature, cx, cy, radius
P_KIND, P_S0, P_LEN, P_X0, P_Y0, P_H0, P_K, P_CX, P_CY, P_R = range(10)
PIECE_COLS = 10


@dataclass(frozen=True)
class Straight:
    """A straight of `length_m`; `None` lets the track solve the length to close the loop."""

    length_m: float | None


@dataclass(frozen=True)
class Arc:
    """A circular arc of `radius_m`, turning `angle_deg` (positive bends left)."""

    radius_m: float
    angle_deg: float


Piece = Straight | Arc


def _close_loop(pieces: list[Piece]) -> list[Piece]:
    """Solve the free straights' lengths so the centerline ends where it starts.

    The end point is linear in straight lengths (arcs fix the headings), so two free
    straights with non-parallel headings close any loop whose turning sums to 360°.
    """
    free = [i for i, p in enumerate(pieces) if isinstance(p, Straight) and p.length_m is None]
    if len(free) != 2:
        raise ValueError("a track needs exactly two straights with length None to close it")
    total_turn = sum(p.angle_deg for p in pieces if isinstance(p, Arc))
    if abs(abs(total_turn) - 360.0) > 1e-9:
        raise ValueError(f"a closed track turns ±360° in all; this one turns {total_turn}°")
    trial = [Straight(0.0) if i in free else p for i, p in enumerate(pieces)]
    end0 = _end_point(trial)
    headings = _piece_headings(trial)
    i, j = free
    mat = np.array(
        [
            [np.cos(headings[i]), np.cos(headings[j])],
            [np.sin(headings[i]), np.sin(headings[j])],
        ]
    )
    if abs(np.linalg.det(mat)) < 1e-3:
        raise ValueError("the two free straights are parallel: free two that are not")
    lengths = np.linalg.solve(mat, -np.asarray(end0))
    if np.any(lengths <= 0):
        raise ValueError(f"closing the loop needs negative straight lengths {lengths}")
    solved = list(trial)
    for idx, length in zip(free, lengths, strict=True):
        solved[idx] = Straight(float(length))
    return solved


def _piece_headings(pieces: list[Piece]) -> list[float]:
    heading = 0.0
    out = []
    for p in pieces:
        out.append(heading)
        if isinstance(p, Arc):
            heading += np.deg2rad(p.angle_deg)
    return out


def _end_point(pieces: list[Piece]) -> tuple[float, float]:
    table = _piece_table(pieces)
    last = table[-1]
    x, y, _ = _pose_on_piece(last, last[P_LEN], 0.0)
    return x, y


def _piece_table(pieces: list[Piece]) -> np.ndarray:
    table = np.zeros((len(pieces), PIECE_COLS))
    s, x, y, h = 0.0, 0.0, 0.0, 0.0
    for i, p in enumerate(pieces):
        row = table[i]
        row[P_S0], row[P_X0], row[P_Y0], row[P_H0] = s, x, y, h
        if isinstance(p, Straight):
            assert p.length_m is not None
            row[P_KIND], row[P_LEN] = KIND_STRAIGHT, p.length_m
        else:
            if p.radius_m <= LANE_WIDTH_M * 2:
                raise ValueError(f"arc radius {p.radius_m} m is too tight for a 12 m road")
            sweep = np.deg2rad(abs(p.angle_deg))
            sign = np.sign(p.angle_deg)
            row[P_KIND], row[P_LEN], row[P_K] = KIND_ARC, p.radius_m * sweep, sign / p.radius_m
            row[P_R] = p.radius_m
            # The center lies on the left normal for a left bend, on the right for a right one.
            row[P_CX] = x - sign * p.radius_m * np.sin(h)
            row[P_CY] = y + sign * p.radius_m * np.cos(h)
        x, y, h = _pose_on_piece(row, row[P_LEN], 0.0)
        s += row[P_LEN]
    return table


@nb.njit(cache=True)
def _pose_on_piece(row: np.ndarray, t: float, d: float) -> tuple[float, float, float]:
    """World (x, y, heading) at distance t along a piece and track position d."""
    h = row[P_H0] + row[P_K] * t
    if row[P_KIND] == KIND_STRAIGHT:
        cx = row[P_X0] + t * np.cos(h)
        cy = row[P_Y0] + t * np.sin(h)
    else:
        sign = 1.0 if row[P_K] > 0 else -1.0
        # Point on the arc: center + R * (radial unit), radial = -sign * left normal.
        cx = row[P_CX] + sign * row[P_R] * np.sin(h)
        cy = row[P_CY] - sign * row[P_R] * np.cos(h)
    # The right normal of heading h is (sin h, -cos h).
    return cx + d * np.sin(h), cy - d * np.cos(h), h


@nb.njit(cache=True)
def _wrap_angle(a: float) -> float:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


@nb.njit(cache=True)
def project_point(table: np.ndarray, x: float, y: float) -> tuple[float, float, float, int]:
    """Exact projection of (x, y) onto the centerline.

    Returns (station in [0, L), signed track position D, road heading at the foot, piece).
    The nearest foot point over all pieces wins, so the lap seam needs no special case.
    """
    best_dist2 = np.inf
    best_s = 0.0
    best_d = 0.0
    best_h = 0.0
    best_i = 0
    for i in range(table.shape[0]):
        row = table[i]
        length = row[P_LEN]
        if row[P_KIND] == KIND_STRAIGHT:
            h = row[P_H0]
            ux, uy = np.cos(h), np.sin(h)
            px, py = x - row[P_X0], y - row[P_Y0]
            t = px * ux + py * uy
            t = min(max(t, 0.0), length)
        else:
            sign = 1.0 if row[P_K] > 0 else -1.0
            radius = row[P_R]
            # Angle travelled along the arc from its start, measured around the center.
            a_start = np.arctan2(row[P_Y0] - row[P_CY], row[P_X0] - row[P_CX])
            a_point = np.arctan2(y - row[P_CY], x - row[P_CX])
            phi = (sign * (a_point - a_start)) % (2.0 * np.pi)
            sweep = length / radius
            if phi > sweep:
                # Outside the arc's span: the nearer end is the foot.
                phi = sweep if (phi - sweep) < (2.0 * np.pi - phi) else 0.0
            t = phi * radius
        fx, fy, h = _pose_on_piece(row, t, 0.0)
        dx, dy = x - fx, y - fy
        dist2 = dx * dx + dy * dy
        if dist2 < best_dist2:
            best_dist2 = dist2
            best_s = row[P_S0] + t
            best_d = dx * np.sin(h) - dy * np.cos(h)
            best_h = h
            best_i = i
    total = table[-1, P_S0] + table[-1, P_LEN]
    # The last piece ends where the first begins (to rounding): that foot is station 0.
    if best_s >= total - 1e-9:
        best_s = 0.0
    return best_s, best_d, _wrap_angle(best_h), best_i


@nb.njit(cache=True)
def piece_at(table: np.ndarray, s: float) -> int:
    """Index of the piece holding station s in [0, L)."""
    lo, hi = 0, table.shape[0] - 1
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if table[mid, P_S0] <= s:
            lo = mid
        else:
            hi = mid - 1
    return lo


@nb.njit(cache=True)
def pose_at_station(table: np.ndarray, s: float, d: float) -> tuple[float, float, float]:
    total = table[-1, P_S0] + table[-1, P_LEN]
    s = s % total
    i = piece_at(table, s)
    return _pose_on_piece(table[i], s - table[i, P_S0], d)


class Track:
    """A closed two-lane road built from pieces; geometry queries in metres and radians."""

    def __init__(self, name: str, pieces: list[Piece], description: str = "") -> None:
        self.name = name
        self.description = description
        self.pieces = _close_loop(list(pieces))
        self.table = _piece_table(self.pieces)
        self.length_m = float(self.table[-1, P_S0] + self.table[-1, P_LEN])
        end_x, end_y = _end_point(self.pieces)
        if np.hypot(end_x, end_y) > 1e-6:
            raise ValueError(f"track {name} does not close: ends at ({end_x}, {end_y})")

    def __repr__(self) -> str:
        return f"Track({self.name!r}, length_m={self.length_m:.1f}, pieces={len(self.pieces)})"

    def project(self, x: float, y: float) -> tuple[float, float, float]:
        """(station in [0, L), signed track position D, heading of the road there)."""
        s, d, h, _ = project_point(self.table, float(x), float(y))
        return s, d, h

    def pose(self, station_m: float, track_position_m: float = 0.0) -> tuple[float, float, float]:
        """World (x, y, road heading) at a station and track position; stations wrap."""
        return pose_at_station(self.table, float(station_m), float(track_position_m))

    def curvature(self, station_m: np.ndarray | float) -> np.ndarray:
        """Signed curvature (1/m, positive bends left) at stations (wrapped)."""
        s = np.mod(np.asarray(station_m, dtype=np.float64), self.length_m)
        idx = np.searchsorted(self.table[:, P_S0], s, side="right") - 1
        return self.table[idx, P_K]

    def sample(self, step_m: float = 1.0, track_position_m: float = 0.0) -> np.ndarray:
        """(N, 3) array of x, y, heading every step_m along the lap at a track position."""
        stations = np.arange(0.0, self.length_m, step_m)
        return np.array([self.pose(s, track_position_m) for s in stations])

    def radii(self) -> list[tuple[float, float]]:
        """(radius m, signed angle deg) of every arc, for documentation and tests."""
        return [(p.radius_m, p.angle_deg) for p in self.pieces if isinstance(p, Arc)]
