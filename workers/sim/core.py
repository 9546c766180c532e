"""The simulation core shared by the single and the batched env: n cars on one road.

One code path steps every car, so a batch of n cars behaves exactly like n single envs.
Kinematics, projection, obstacle distances and the range sensor run in compiled kernels;
obstacle collisions are detected by pymunk, queried only for cars near a barricade.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np
import pymunk

from workers.sim.car import CAR_LENGTH_M, CAR_WIDTH_M, DT_S, SUBSTEPS, integrate
from workers.sim.layouts import BARRICADE_LENGTH_M, BARRICADE_WIDTH_M, Layout, get_layout
from workers.sim.lookahead import LOOKAHEAD_SIZE, lookahead_features
from workers.sim.observation import (
    OBS_SIZE,
    STATE_SIZE,
    observe_parallel,
    observe_serial,
    state_size,
)
from workers.sim.preview import PREVIEW_SIZE, curvature_preview
from workers.sim.reward import RewardFn, StepBatch
from workers.sim.sensor import (
    MAX_SENSOR_RANGE_M,
    NUM_RAYS,
    RANGE_M,
    RAY_OFFSETS_RAD,
    SensorGeometry,
)
from workers.sim.track import HALF_ROAD_M, RIGHT_LANE_CENTER_M, Track
from workers.sim.tracks import get_track

MIN_SPEED_KMH = 5.0  # slower than this ends the episode
WRONG_WAY_RAD = np.pi / 2  # heading this far from the road's direction ends the episode
DEFAULT_START_SPEED_KMH = 60.0


class EndReason(StrEnum):
    """Why an episode ended (`info["end_reason"]`; "" while it runs). Listed by priority:
    when several happen in one step, the first listed is reported."""

    COLLISION = "collision"
    OFF_ROAD = "off_road"
    WRONG_WAY = "wrong_way"
    TOO_SLOW = "too_slow"
    ROUNDS_COMPLETED = "rounds_completed"  # truncation, not a failure


END_REASONS: tuple[str, ...] = tuple(r.value for r in EndReason)
# A pymunk query is needed only when the car's and a barricade's bounding circles overlap.
NEAR_OBSTACLE_M = (
    np.hypot(CAR_LENGTH_M, CAR_WIDTH_M) / 2 + np.hypot(BARRICADE_LENGTH_M, BARRICADE_WIDTH_M) / 2
) + 0.1
PARALLEL_MIN_CARS = 8  # below this, threading costs more than it saves
# pymunk collision categories: the car collides with barricades only, never road edges.
CAT_OBSTACLE, CAT_EDGE, CAT_CAR = 0b001, 0b010, 0b100


@dataclass
class StartState:
    """Where and how a car starts; arrays of shape (n,)."""

    station_m: np.ndarray
    track_position_m: np.ndarray
    speed_kmh: np.ndarray
    heading_rad: np.ndarray  # relative to the road


@dataclass
class StepResult:
    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    end_reason: np.ndarray  # object array of str, "" while running
    reward_terms: dict[str, np.ndarray]


class SimCore:
    def __init__(
        self,
        num_cars: int,
        track: str | Track = "paper",
        layout: str | Layout = "paper17",
        layout_seed: int | None = None,
        reward_fn: RewardFn | None = None,
        max_rounds: int = 2,
        sensor: str = "analytic",
        sensor_range_m: float = RANGE_M,
        lookahead_features: bool = False,
        curvature_preview: bool = False,
    ) -> None:
        if num_cars < 1:
            raise ValueError(f"num_cars must be at least 1, got {num_cars}")
        if max_rounds < 1:
            raise ValueError(f"max_rounds must be at least 1, got {max_rounds}")
        if sensor not in ("analytic", "pymunk"):
            raise ValueError(f"unknown sensor {sensor!r}; choose 'analytic' or 'pymunk'")
        if not 10.0 <= sensor_range_m <= MAX_SENSOR_RANGE_M:
            raise ValueError(
                f"sensor_range_m must be within 10-{MAX_SENSOR_RANGE_M:.0f} m, got {sensor_range_m}"
            )
        if sensor == "pymunk" and sensor_range_m != RANGE_M:
            raise ValueError(f"the pymunk reference sensor reads {RANGE_M:.0f} m only")
        self.track = get_track(track) if isinstance(track, str) else track
        self.layout = (
            get_layout(layout, self.track, layout_seed) if isinstance(layout, str) else layout
        )
        self.n = num_cars
        self.reward_fn = reward_fn
        self.max_rounds = max_rounds
        self.sensor = sensor
        self.sensor_range_m = float(sensor_range_m)
        # Road data past the sensor range appended to the state (workers.sim.lookahead).
        self.lookahead_features = bool(lookahead_features)
        # The curvature just ahead appended after them (workers.sim.preview).
        self.curvature_preview = bool(curvature_preview)
        self.state_size = state_size(self.lookahead_features, self.curvature_preview)
        self.geometry = SensorGeometry.build(self.track, self.layout)
        self._cos_off = np.cos(RAY_OFFSETS_RAD)
        self._sin_off = np.sin(RAY_OFFSETS_RAD)
        self._observe = observe_parallel if num_cars >= PARALLEL_MIN_CARS else observe_serial
        self._build_space()
        n = num_cars
        self.x, self.y, self.h, self.v = (np.zeros(n) for _ in range(4))
        self.steer, self.torque = np.zeros(n), np.zeros(n)
        self.station_lap = np.zeros(n)  # in [0, L)
        self.station = np.zeros(n)  # cumulative
        self.start_station = np.zeros(n)
        self.track_pos, self.rel_heading = np.zeros(n), np.zeros(n)
        self.steps = np.zeros(n, dtype=np.int64)
        self.obs = np.zeros((n, OBS_SIZE))
        self.prev_obs = np.zeros((n, OBS_SIZE))
        self.rays = np.zeros((n, NUM_RAYS))
        self.lookahead = np.zeros((n, LOOKAHEAD_SIZE))
        self.preview = np.zeros((n, PREVIEW_SIZE))
        self._poses = np.zeros((n, SUBSTEPS, 3))
        self._near = np.zeros((n, SUBSTEPS), dtype=np.bool_)
        self._centers = np.ascontiguousarray(self.layout.centers.reshape(-1, 2))
        self._all = np.ones(n, dtype=bool)

    # --- pymunk ----------------------------------------------------------------------------
    def _build_space(self) -> None:
        self.space = pymunk.Space()
        for poly in self.layout.polygons:
            shape = pymunk.Poly(self.space.static_body, [tuple(p) for p in poly])
            shape.filter = pymunk.ShapeFilter(categories=CAT_OBSTACLE)
            self.space.add(shape)
        if self.sensor == "pymunk":
            # The reference sensor needs the road edges as shapes: fine polylines (1 m).
            for d in (-HALF_ROAD_M, HALF_ROAD_M):
                pts = self.track.sample(1.0, d)[:, :2]
                for a, b in zip(pts, np.roll(pts, -1, axis=0), strict=True):
                    edge = pymunk.Segment(self.space.static_body, tuple(a), tuple(b), 0)
                    edge.filter = pymunk.ShapeFilter(categories=CAT_EDGE)
                    self.space.add(edge)
        self._bodies = []
        self._shapes = []
        for _ in range(self.n):
            body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
            self._bodies.append(body)
            shape = pymunk.Poly.create_box(body, (CAR_LENGTH_M, CAR_WIDTH_M))
            shape.filter = pymunk.ShapeFilter(categories=CAT_CAR, mask=CAT_OBSTACLE)
            self._shapes.append(shape)
        self._filter = pymunk.ShapeFilter(mask=CAT_OBSTACLE | CAT_EDGE)

    def _collides(self, i: int, x: float, y: float, h: float) -> bool:
        body = self._bodies[i]
        body.position = (x, y)
        body.angle = h
        return bool(self.space.shape_query(self._shapes[i]))

    # --- episode control -------------------------------------------------------------------
    def validate_start(self, start: StartState, ids: np.ndarray) -> None:
        L = self.track.length_m
        for name in ("station_m", "track_position_m", "speed_kmh", "heading_rad"):
            arr = getattr(start, name)
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"start {name} must be finite, got {arr}")
        limit = HALF_ROAD_M - CAR_WIDTH_M / 2
        if np.any(np.abs(start.track_position_m) > limit):
            raise ValueError(
                f"start track_position_m {start.track_position_m} puts the car off the road; "
                f"use a value within ±{limit:.1f} m (right lane +{RIGHT_LANE_CENTER_M:.0f})"
            )
        if np.any(start.speed_kmh < MIN_SPEED_KMH) or np.any(start.speed_kmh > 100.0):
            raise ValueError(
                f"start speed_kmh {start.speed_kmh} must lie in [{MIN_SPEED_KMH}, 100] "
                f"(below {MIN_SPEED_KMH} km/h the episode would end at once)"
            )
        if np.any(np.abs(start.heading_rad) >= WRONG_WAY_RAD):
            raise ValueError(f"start heading_rad {start.heading_rad} must be within ±π/2")
        for k, i in enumerate(ids):
            x, y, road_h = self.track.pose(start.station_m[k] % L, start.track_position_m[k])
            if self._collides(int(i), x, y, road_h + start.heading_rad[k]):
                raise ValueError(
                    f"start station {start.station_m[k]:.1f} m, D {start.track_position_m[k]} m "
                    "is inside an obstacle; choose another station or lane"
                )

    def clearance(self, stations_m: np.ndarray, track_positions_m: np.ndarray) -> np.ndarray:
        """Distance along the road (m) to the nearest barricade in the same lane."""
        L = self.track.length_m
        out = np.full(len(stations_m), np.inf)
        for s_obs, d_obs in zip(self.layout.stations_m, self.layout.track_positions_m, strict=True):
            gap = np.abs((stations_m - s_obs + L / 2) % L - L / 2)
            same = np.sign(track_positions_m) == np.sign(d_obs)
            out = np.where(same, np.minimum(out, gap), out)
        return out

    def reset(self, ids: np.ndarray, start: StartState, rng: np.random.Generator) -> None:
        """Place cars `ids` at their start states (validated first: nothing half-reset)."""
        self.validate_start(start, ids)
        L = self.track.length_m
        for k, i in enumerate(ids):
            s = float(start.station_m[k] % L)
            x, y, road_h = self.track.pose(s, float(start.track_position_m[k]))
            self.x[i], self.y[i], self.h[i] = x, y, road_h + float(start.heading_rad[k])
            self.v[i] = float(start.speed_kmh[k]) / 3.6
            self.station_lap[i] = s
            self.station[i] = s
            self.start_station[i] = s
        self.steer[ids] = 0.0
        self.torque[ids] = 0.0
        self.steps[ids] = 0
        mask = np.zeros(self.n, dtype=bool)
        mask[ids] = True
        self._observe_cars(mask)
        self.prev_obs[ids] = self.obs[ids]
        if self.reward_fn is not None:
            self.reward_fn.reset(np.asarray(ids), rng)

    def _observe_cars(self, mask: np.ndarray) -> None:
        if self.sensor == "pymunk":
            self._observe_reference(mask)
            return
        idx = np.flatnonzero(mask)
        full = len(idx) == self.n
        sel = slice(None) if full else idx
        station = self.station_lap[sel].copy()
        track_pos = self.track_pos[sel].copy()
        rel = self.rel_heading[sel].copy()
        obs = np.ascontiguousarray(self.obs[sel])
        rays = np.ascontiguousarray(self.rays[sel])
        self._observe(
            self.track.table,
            self.track.length_m,
            np.ascontiguousarray(self.x[sel]),
            np.ascontiguousarray(self.y[sel]),
            np.ascontiguousarray(self.h[sel]),
            np.ascontiguousarray(self.v[sel]),
            np.ascontiguousarray(self.steer[sel]),
            np.ascontiguousarray(self.torque[sel]),
            self.layout.stations_m,
            self.layout.track_positions_m,
            self.geometry.segments,
            self.geometry.arcs,
            self._cos_off,
            self._sin_off,
            self.sensor_range_m,
            station,
            track_pos,
            rel,
            obs,
            rays,
        )
        self.station_lap[sel], self.track_pos[sel], self.rel_heading[sel] = station, track_pos, rel
        self.obs[sel], self.rays[sel] = obs, rays
        if self.lookahead_features:
            self.lookahead[sel] = lookahead_features(
                self.track, self.layout.stations_m, self.layout.track_positions_m, station,
                self.sensor_range_m,
            )  # fmt: skip
        if self.curvature_preview:
            self.preview[sel] = curvature_preview(self.track, station)

    def _observe_reference(self, mask: np.ndarray) -> None:
        """The benchmark's baseline: the same state, with one pymunk query per ray."""
        from workers.sim.sensor import cast_rays_reference

        saved = self.geometry
        # Kinematic observation without rays, then the rays from pymunk.
        self.geometry = SensorGeometry(np.zeros((0, 7)), np.zeros((0, 9)))
        try:
            self.sensor = "analytic"
            self._observe_cars(mask)
        finally:
            self.sensor = "pymunk"
            self.geometry = saved
        flt = self._filter

        def query(a: tuple[float, float], b: tuple[float, float]):
            return self.space.segment_query_first(a, b, 0.0, flt)

        for i in np.flatnonzero(mask):
            if abs(self.track_pos[i]) > HALF_ROAD_M:
                self.rays[i] = -1.0
            else:
                self.rays[i] = cast_rays_reference(query, self.x[i], self.y[i], self.h[i]) / RANGE_M

    def state(self) -> np.ndarray:
        """(n, 310) float32: current observation, previous observation, rays; then the
        look-ahead features (7) and the curvature preview (6) where they are on."""
        out = np.empty((self.n, self.state_size), dtype=np.float32)
        out[:, :OBS_SIZE] = self.obs
        out[:, OBS_SIZE : 2 * OBS_SIZE] = self.prev_obs
        out[:, 2 * OBS_SIZE : STATE_SIZE] = self.rays
        col = STATE_SIZE
        if self.lookahead_features:
            out[:, col : col + LOOKAHEAD_SIZE] = self.lookahead
            col += LOOKAHEAD_SIZE
        if self.curvature_preview:
            out[:, col : col + PREVIEW_SIZE] = self.preview
        return out

    # --- stepping --------------------------------------------------------------------------
    def step(self, actions: np.ndarray, active: np.ndarray | None = None) -> StepResult:
        """Advance active cars by one 10 Hz policy step with clipped actions (n, 2)."""
        active = self._all if active is None else active
        actions = np.clip(actions, -1.0, 1.0)
        prev_steer, prev_torque = self.steer.copy(), self.torque.copy()
        self.prev_obs[active] = self.obs[active]
        self.steer = np.where(active, actions[:, 0], self.steer)
        self.torque = np.where(active, actions[:, 1], self.torque)
        prev_station_lap = self.station_lap.copy()
        integrate(
            self.x, self.y, self.h, self.v, self.steer, self.torque, active, SUBSTEPS, DT_S,
            self._poses, self._centers, NEAR_OBSTACLE_M, self._near,
        )  # fmt: skip
        collided = self._check_collisions()
        self._observe_cars(active)
        L = self.track.length_m
        ds = (self.station_lap - prev_station_lap + L / 2) % L - L / 2
        self.station = np.where(active, self.station + ds, self.station)
        self.steps[active] += 1

        speed_kmh = self.v * 3.6
        reason = np.full(self.n, "", dtype=object)
        # Priority when several happen at once: the physical event first (later wins).
        checks = (
            (EndReason.TOO_SLOW, speed_kmh < MIN_SPEED_KMH),
            (EndReason.WRONG_WAY, np.abs(self.rel_heading) > WRONG_WAY_RAD),
            (EndReason.OFF_ROAD, np.abs(self.track_pos) > HALF_ROAD_M),
            (EndReason.COLLISION, collided),
        )
        for name, hit in checks:
            reason[hit & active] = name.value
        terminated = (reason != "") & active
        rounds = self.rounds_completed()
        truncated = active & ~terminated & (rounds >= self.max_rounds)
        reason[truncated] = EndReason.ROUNDS_COMPLETED.value

        reward = np.zeros(self.n)
        terms: dict[str, np.ndarray] = {}
        if self.reward_fn is not None:
            batch = StepBatch(
                station_m=self.station.copy(),
                station_in_lap_m=self.station_lap.copy(),
                track_position_m=self.track_pos.copy(),
                speed_kmh=speed_kmh,
                steering=self.steer.copy(),
                torque=self.torque.copy(),
                prev_steering=prev_steer,
                prev_torque=prev_torque,
                terminated=terminated.copy(),
            )
            reward, terms = self.reward_fn(batch)
            reward = np.where(active, np.asarray(reward, dtype=np.float64), 0.0)
        return StepResult(reward, terminated, truncated, reason, terms)

    def _check_collisions(self) -> np.ndarray:
        collided = np.zeros(self.n, dtype=bool)
        near = self._near
        if not near.any():
            return collided
        for i in np.flatnonzero(near.any(axis=1)):
            for k in np.flatnonzero(near[i]):
                px, py, ph = self._poses[i, k]
                if self._collides(int(i), px, py, ph):
                    collided[i] = True
                    # The car stops where it hit.
                    self.x[i], self.y[i], self.h[i] = px, py, ph
                    break
        return collided

    def rounds_completed(self) -> np.ndarray:
        return np.floor((self.station - self.start_station) / self.track.length_m + 1e-9).astype(
            np.int64
        )

    def info_arrays(self, result: StepResult | None) -> dict[str, np.ndarray]:
        L = self.track.length_m
        info: dict[str, np.ndarray] = {
            "s": self.station.copy(),
            "station_in_lap": self.station_lap.copy(),
            "lap": np.floor(self.station / L).astype(np.int64),
            "rounds_completed": self.rounds_completed(),
            "D": self.track_pos.copy(),
            "V": self.v * 3.6,
            "x": self.x.copy(),
            "y": self.y.copy(),
            "heading": (self.h + np.pi) % (2 * np.pi) - np.pi,
            "rel_heading": self.rel_heading.copy(),
            "steering": self.steer.copy(),
            "torque": self.torque.copy(),
            "steps": self.steps.copy(),
        }
        if result is not None:
            info["end_reason"] = result.end_reason
            info["reward_terms"] = result.reward_terms  # type: ignore[assignment]
        else:
            info["end_reason"] = np.full(self.n, "", dtype=object)
        return info
