"""The range sensor: 288 rays over 360° (1.25° apart) out to 300 m.

Rays hit obstacle polygons and both road edges. The edges are exact offset curves of the
centerline, so they are straight segments and circular arcs: the sensor intersects rays
with those analytically (no polyline approximation), which is both exact and fast.
Each primitive carries a bounding circle, so only what lies within range is tested.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from workers.sim.layouts import Layout
from workers.sim.track import (
    HALF_ROAD_M,
    KIND_STRAIGHT,
    P_CX,
    P_CY,
    P_K,
    P_LEN,
    P_R,
    P_X0,
    P_Y0,
    Track,
    _pose_on_piece,
)

NUM_RAYS = 288
RAY_STEP_DEG = 360.0 / NUM_RAYS  # 1.25°
RANGE_M = 300.0  # the paper's field of view (the default)
# Longer ranges test the paper's field-of-view hypothesis (Fig 11): SimCore(sensor_range_m=...).
MAX_SENSOR_RANGE_M = 2000.0
RAY_OFFSETS_RAD = np.deg2rad(np.arange(NUM_RAYS) * RAY_STEP_DEG)  # 0 = straight ahead, CCW
# Two edge primitives share their end point at a piece joint, and rounding can put a hit
# there a hair outside both: each primitive reaches this far past its ends (m).
JOINT_TOL_M = 1e-6

# Segment table columns: x0, y0, x1, y1, bound cx, bound cy, bound r
# Arc table columns: cx, cy, r, angle at start, sweep, sign, bound cx, bound cy, bound r
ARC_COLS = 9


@dataclass(frozen=True)
class SensorGeometry:
    """Everything the rays can hit, as flat float64 tables for the compiled kernel."""

    segments: np.ndarray  # (S, 7) road-edge straights and obstacle sides
    arcs: np.ndarray  # (A, 9) road-edge arcs

    @classmethod
    def build(cls, track: Track, layout: Layout | None) -> SensorGeometry:
        segments: list[list[float]] = []
        arcs: list[list[float]] = []
        for row in track.table:
            for d in (-HALF_ROAD_M, HALF_ROAD_M):
                if row[0] == KIND_STRAIGHT:
                    x0, y0, _ = _pose_on_piece(row, 0.0, d)
                    x1, y1, _ = _pose_on_piece(row, row[P_LEN], d)
                    segments.append(_segment(x0, y0, x1, y1))
                else:
                    arcs.append(_arc(row, d))
        if layout is not None:
            for poly in layout.polygons:
                for k in range(4):
                    (x0, y0), (x1, y1) = poly[k], poly[(k + 1) % 4]
                    segments.append(_segment(x0, y0, x1, y1))
        seg = np.array(segments, dtype=np.float64).reshape(-1, 7)
        arc = np.array(arcs, dtype=np.float64).reshape(-1, ARC_COLS)
        return cls(seg, arc)


def _segment(x0: float, y0: float, x1: float, y1: float) -> list[float]:
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    return [x0, y0, x1, y1, cx, cy, float(np.hypot(x1 - x0, y1 - y0) / 2)]


def _arc(row: np.ndarray, d: float) -> list[float]:
    sign = 1.0 if row[P_K] > 0 else -1.0
    # An offset d to the right moves away from the center on a left bend.
    radius = row[P_R] + sign * d
    a_start = float(np.arctan2(row[P_Y0] - row[P_CY], row[P_X0] - row[P_CX]))
    sweep = row[P_LEN] / row[P_R]
    # Bounding circle from samples; the margin covers the sag between samples.
    samples = np.array([_pose_on_piece(row, t, d)[:2] for t in np.linspace(0, row[P_LEN], 33)])
    center = samples.mean(axis=0)
    chord = radius * sweep / 32
    bound = float(np.max(np.hypot(*(samples - center).T)) + chord**2 / (8 * radius) + 1e-6)
    return [row[P_CX], row[P_CY], radius, a_start, sweep, sign, center[0], center[1], bound]


@nb.njit(cache=True, fastmath=False)
def cast_rays(
    x: float,
    y: float,
    heading: float,
    segments: np.ndarray,
    arcs: np.ndarray,
    cos_off: np.ndarray,
    sin_off: np.ndarray,
    range_m: float,
    out: np.ndarray,
    joint_tol: float = JOINT_TOL_M,
) -> None:
    """Distances (m, capped at range_m) along each ray from (x, y) into `out`.

    A primitive counts a hit up to `joint_tol` metres past its ends, so that a ray through
    a joint of two pieces is not lost to rounding on both sides."""
    n_rays = cos_off.shape[0]
    for k in range(n_rays):
        out[k] = range_m
    ch, sh = np.cos(heading), np.sin(heading)
    # Segments: straight road edges and obstacle sides.
    for i in range(segments.shape[0]):
        seg = segments[i]
        bx, by = seg[4] - x, seg[5] - y
        if np.sqrt(bx * bx + by * by) - seg[6] > range_m:
            continue
        ax, ay = seg[0] - x, seg[1] - y
        ex, ey = seg[2] - seg[0], seg[3] - seg[1]
        w_tol = joint_tol / max(2.0 * seg[6], 1e-12)  # as a fraction of the length
        for k in range(n_rays):
            ux = ch * cos_off[k] - sh * sin_off[k]
            uy = sh * cos_off[k] + ch * sin_off[k]
            denom = ux * ey - uy * ex
            if denom == 0.0:
                continue
            t = (ax * ey - ay * ex) / denom
            if t < 0.0 or t >= out[k]:
                continue
            w = (ax * uy - ay * ux) / denom
            if -w_tol <= w <= 1.0 + w_tol:
                out[k] = t
    # Arcs: curved road edges, intersected as circles and kept within the arc's span.
    two_pi = 2.0 * np.pi
    for i in range(arcs.shape[0]):
        arc = arcs[i]
        bx, by = arc[6] - x, arc[7] - y
        if np.sqrt(bx * bx + by * by) - arc[8] > range_m:
            continue
        cx, cy, r, a0, sweep, sign = arc[0], arc[1], arc[2], arc[3], arc[4], arc[5]
        px, py = x - cx, y - cy
        c = px * px + py * py - r * r
        a_tol = joint_tol / r  # as an angle
        for k in range(n_rays):
            ux = ch * cos_off[k] - sh * sin_off[k]
            uy = sh * cos_off[k] + ch * sin_off[k]
            b = ux * px + uy * py
            disc = b * b - c
            if disc < 0.0:
                continue
            root = np.sqrt(disc)
            for t in (-b - root, -b + root):
                if t < 0.0 or t >= out[k]:
                    continue
                qx, qy = px + t * ux, py + t * uy
                phi = (sign * (np.arctan2(qy, qx) - a0)) % two_pi
                if phi <= sweep + a_tol or phi >= two_pi - a_tol:
                    out[k] = t
                    break


def cast_rays_reference(space_query, x: float, y: float, heading: float) -> np.ndarray:
    """The straightforward sensor: one pymunk segment query per ray (for the benchmark)."""
    out = np.full(NUM_RAYS, RANGE_M)
    for k, off in enumerate(RAY_OFFSETS_RAD):
        a = heading + off
        end = (x + RANGE_M * np.cos(a), y + RANGE_M * np.sin(a))
        hit = space_query((x, y), end)
        if hit is not None:
            out[k] = hit.alpha * RANGE_M
    return out
