"""What the 3D view draws, as viser scene nodes: road, markings, barricades, trajectories
coloured by speed, the human's 99 % D band as a ribbon, and the car.

Pure functions of data (no database, no threads), so a test can check the handles. World
coordinates are shifted by `origin` (the track's middle) so that the client's float32
geometry keeps centimetres on a 5 km track; the scene is z-up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import viser

from workers.sim.car import CAR_LENGTH_M, CAR_WIDTH_M, MAX_SPEED_KMH
from workers.sim.layouts import BARRICADE_LENGTH_M, BARRICADE_WIDTH_M, Layout
from workers.sim.track import HALF_ROAD_M, Track

STEP_M = 2.0  # spacing of the road's polylines
CAR_HEIGHT_M = 1.4
BARRICADE_HEIGHT_M = 1.0
DASH_M = 6.0
ROAD_RGB = (74, 77, 82)
LINE_RGB = (240, 240, 240)
BARRICADE_RGB = (216, 69, 43)
BAND_RGB = (60, 200, 90)
CAR_RGB = (42, 111, 219)
TRAJ_Z_M = {"human": 0.12, "agent": 0.22}  # agent drawn just above the human


@dataclass(frozen=True)
class Frame:
    """Where the scene's origin lies in the world (m)."""

    x: float
    y: float

    def shift(self, xy: np.ndarray) -> np.ndarray:
        return np.asarray(xy, dtype=np.float64) - np.array([self.x, self.y])


def frame_of(track: Track) -> Frame:
    pts = track.sample(10.0, 0.0)[:, :2]
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    mid = (lo + hi) / 2
    return Frame(float(mid[0]), float(mid[1]))


def offset_line(track: Track, stations_m: np.ndarray, d_m: np.ndarray) -> np.ndarray:
    """World (x, y) at stations and signed track positions (D > 0: right of travel)."""
    xs = np.empty((len(stations_m), 2))
    for i, (s, d) in enumerate(zip(stations_m, d_m, strict=True)):
        x, y, _ = track.pose(float(s) % track.length_m, float(d))
        xs[i] = x, y
    return xs


def speed_colors(v_kmh: np.ndarray) -> np.ndarray:
    """uint8 RGB from blue (slow) through green to red (the 100 km/h limit)."""
    u = np.clip(np.asarray(v_kmh, dtype=np.float64) / MAX_SPEED_KMH, 0.0, 1.0)
    r = np.clip(2.0 * u - 0.6, 0, 1)
    g = np.clip(1.6 - np.abs(2.4 * u - 1.2) * 1.3, 0, 1)
    b = np.clip(1.0 - 2.0 * u, 0, 1)
    return (np.column_stack([r, g, b]) * 255).astype(np.uint8)


def _strip(left: np.ndarray, right: np.ndarray, z: float, closed: bool) -> tuple:
    n = len(left)
    verts = np.empty((2 * n, 3), dtype=np.float32)
    verts[0::2, :2], verts[1::2, :2] = left, right
    verts[:, 2] = z
    segs = n if closed else n - 1
    i = np.arange(segs)
    a, b = 2 * i, 2 * ((i + 1) % n)
    faces = np.concatenate([np.column_stack([a, a + 1, b]), np.column_stack([a + 1, b + 1, b])])
    return verts, faces.astype(np.uint32)


def _segments(points: np.ndarray, z: float, keep: np.ndarray | None = None) -> np.ndarray:
    p = np.column_stack([points, np.full(len(points), z)]).astype(np.float32)
    seg = np.stack([p[:-1], p[1:]], axis=1)
    return seg if keep is None else seg[keep]


def add_road(
    scene: viser.SceneApi, track: Track, layout: Layout, frame: Frame
) -> dict[str, object]:
    """Road surface, edge lines, the dashed lane divider and the barricades."""
    stations = np.arange(0.0, track.length_m, STEP_M)
    left = frame.shift(track.sample(STEP_M, -HALF_ROAD_M)[:, :2])
    right = frame.shift(track.sample(STEP_M, HALF_ROAD_M)[:, :2])
    center = frame.shift(track.sample(STEP_M, 0.0)[:, :2])
    verts, faces = _strip(left, right, 0.0, closed=True)
    handles: dict[str, object] = {
        "road": scene.add_mesh_simple(
            "/road/surface", verts, faces, color=ROAD_RGB, side="double", flat_shading=True
        )
    }
    closed = lambda a: np.vstack([a, a[:1]])  # noqa: E731
    edges = np.concatenate([_segments(closed(left), 0.03), _segments(closed(right), 0.03)], axis=0)
    handles["edges"] = scene.add_line_segments(
        "/road/edges", edges, LINE_RGB, thickness=0.2, thickness_units="world"
    )
    dash = (np.floor(stations / DASH_M) % 2 == 0)[: len(center)]
    handles["divider"] = scene.add_line_segments(
        "/road/divider",
        _segments(closed(center), 0.03, keep=dash),
        LINE_RGB,
        thickness=0.15,
        thickness_units="world",
    )
    boxes = []
    for k, (s, d) in enumerate(zip(layout.stations_m, layout.track_positions_m, strict=True)):
        x, y, h = track.pose(float(s), float(d))
        px, py = frame.shift(np.array([x, y]))
        boxes.append(
            scene.add_box(
                f"/road/barricades/{k}",
                color=BARRICADE_RGB,
                dimensions=(BARRICADE_LENGTH_M, BARRICADE_WIDTH_M, BARRICADE_HEIGHT_M),
                position=(px, py, BARRICADE_HEIGHT_M / 2),
                wxyz=yaw_wxyz(h),
            )
        )
    handles["barricades"] = boxes
    return handles


def yaw_wxyz(heading_rad: float) -> tuple[float, float, float, float]:
    return (float(np.cos(heading_rad / 2)), 0.0, 0.0, float(np.sin(heading_rad / 2)))


def add_trajectory(
    scene: viser.SceneApi,
    name: str,
    x_m: np.ndarray,
    y_m: np.ndarray,
    v_kmh: np.ndarray,
    frame: Frame,
    group: str = "human",
) -> viser.LineSegmentsHandle:
    """A drive's path, each segment coloured by the speed at its start."""
    pts = frame.shift(np.column_stack([x_m, y_m]))
    seg = _segments(pts, TRAJ_Z_M[group])
    c = speed_colors(np.asarray(v_kmh)[:-1])
    colors = np.stack([c, c], axis=1)
    return scene.add_line_segments(
        f"/traj/{group}/{name}", seg, colors, thickness=0.35, thickness_units="world"
    )


def add_band(
    scene: viser.SceneApi,
    track: Track,
    stations_m: np.ndarray,
    lower_m: np.ndarray,
    upper_m: np.ndarray,
    frame: Frame,
    name: str = "/band/human_D",
) -> viser.MeshHandle:
    """The 99 % band of D(s) as a translucent ribbon on the road."""
    lo = frame.shift(offset_line(track, stations_m, lower_m))
    hi = frame.shift(offset_line(track, stations_m, upper_m))
    closed = bool(stations_m[-1] + 2 * STEP_M >= track.length_m)
    verts, faces = _strip(lo, hi, 0.06, closed=closed)
    return scene.add_mesh_simple(
        name, verts, faces, color=BAND_RGB, opacity=0.35, side="double", flat_shading=True
    )


def add_car(scene: viser.SceneApi) -> tuple[viser.FrameHandle, viser.BoxHandle]:
    """A box of the simulator's car under a frame that replay moves."""
    car = scene.add_frame("/car", show_axes=False)
    body = scene.add_box(
        "/car/body",
        color=CAR_RGB,
        dimensions=(CAR_LENGTH_M, CAR_WIDTH_M, CAR_HEIGHT_M),
        position=(0.0, 0.0, CAR_HEIGHT_M / 2),
    )
    return car, body


def place_car(car: viser.FrameHandle, x: float, y: float, heading: float, frame: Frame) -> None:
    px, py = frame.shift(np.array([x, y]))
    car.position = (float(px), float(py), 0.0)
    car.wxyz = yaw_wxyz(heading)
