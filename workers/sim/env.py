"""The obstacle-avoidance driving task as a Gymnasium environment (one car)."""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from workers.sim.core import SimCore
from workers.sim.layouts import Layout
from workers.sim.observation import state_bounds
from workers.sim.reward import RewardFn
from workers.sim.sensor import RANGE_M
from workers.sim.start import start_from_options
from workers.sim.track import Track


def check_actions(actions: Any, shape: tuple[int, ...]) -> np.ndarray:
    """Actions as float64 of the given shape; wrong shape or NaN gets a clear error."""
    try:
        arr = np.asarray(actions, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"action must be numbers of shape {shape}, got {actions!r}") from None
    if arr.shape != shape:
        raise ValueError(
            f"action must have shape {shape} (steering, torque in [-1, 1]), got {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"action must be finite (no NaN or inf), got {arr}")
    return arr


class DrivingEnv(gym.Env):
    """Drive a two-lane closed track and pass barricades, as a human expert would.

    ## Action Space
    `Box(-1, 1, (2,), float32)`: steering (±1 = ±25° wheel angle, positive turns left)
    and torque (positive accelerates up to 3.5 m/s², negative brakes up to 8 m/s²).
    Actions outside [-1, 1] are clipped; the clipped values are what the car, the
    observation and the reward see. A wrong shape or a NaN raises ValueError.

    ## Observation Space
    `Box(310,)` float32: the current observation (11), the previous one (11) and the 288
    range-sensor rays, scaled as the paper's Table I (see `workers.sim.observation`):
    steering, torque, speed/100 km/h, heading relative to the road/π, D/6 m,
    (D-3)/9, (D+3)/9, then the nearest barricade front-right, front-left, back-right,
    back-left over 300 m; rays are distances over 300 m, ray k at 1.25°·k CCW from ahead,
    all -1 while off the road.

    ## Rewards
    Pluggable: `reward_fn` (see `workers.sim.reward.RewardFn`) gets every step's station,
    D, speed and commands and returns the reward and its named terms (in
    `info["reward_terms"]`). Without one, the reward is 0.

    ## Starting State
    By default the start line (station 0), right lane center (D = +3 m), 60 km/h, heading
    along the road. `reset(options=...)` takes `station_m`, `track_position_m`,
    `speed_kmh` (5-100) and `heading_rad` (relative to the road, within ±π/2), e.g. a
    reference state of a human drive; `random_start=True` draws the station uniformly
    and the speed from U(30, 90) km/h. A start off the road or inside a barricade raises
    ValueError and changes nothing.

    ## Episode End
    Terminated on collision with a barricade (pymunk), off road (|D| > 6 m at the car's
    center), speed below 5 km/h, or heading more than 90° from the road direction
    (`info["end_reason"]`: collision, off_road, too_slow, wrong_way). Truncated after
    `max_rounds` completed rounds (`rounds_completed`).

    ## Arguments
    `track` ("paper" 4.7 km, "gen314" 3.14 km), `layout` ("paper17", "alternating",
    "gaussian", "clusters", "none"), `layout_seed` (generated layouts), `reward_fn`,
    `max_rounds` (2), `sensor` ("analytic"; "pymunk" is the slow reference),
    `sensor_range_m` (the field of view of the rays and obstacle features, paper: 300 m),
    `lookahead_features` (False; True appends 7 values of road data past the sensor range,
    the state is then `Box(317,)`: see `workers.sim.lookahead`), `curvature_preview`
    (False; True appends the curvature 0-250 m ahead, 6 values: `workers.sim.preview`).

    `info`: s (cumulative station, m), station_in_lap, lap, rounds_completed, D (m),
    V (km/h), x, y, heading (world, rad), rel_heading, steering, torque, steps,
    end_reason, reward_terms.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": [], "render_fps": 10}

    def __init__(
        self,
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
        self.core = SimCore(1, track, layout, layout_seed, reward_fn, max_rounds, sensor,
                            sensor_range_m, lookahead_features, curvature_preview)  # fmt: skip
        self.track = self.core.track
        self.layout = self.core.layout
        low, high = state_bounds(self.core.lookahead_features, self.core.curvature_preview)
        self.observation_space = gym.spaces.Box(low, high, dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._ended = True

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        options = dict(options or {})
        options.pop("reset_mask", None)
        start = start_from_options(options, 1, self.np_random, self.track, self.core.clearance)
        self.core.reset(np.array([0]), start, self.np_random)
        self._ended = False
        return self._obs(), self._info(None)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._ended:
            raise RuntimeError("the episode has ended (or never started): call reset() first")
        act = check_actions(action, (2,))
        result = self.core.step(act[None, :])
        terminated, truncated = bool(result.terminated[0]), bool(result.truncated[0])
        self._ended = terminated or truncated
        return self._obs(), float(result.reward[0]), terminated, truncated, self._info(result)

    def _obs(self) -> np.ndarray:
        # The kernels clamp every value to its range, so the state is inside the space.
        return self.core.state()[0]

    def _info(self, result) -> dict[str, Any]:
        arrays = self.core.info_arrays(result)
        info: dict[str, Any] = {}
        for key, value in arrays.items():
            if key == "reward_terms":
                info[key] = {k: float(np.asarray(v)[0]) for k, v in value.items()}
            elif key == "end_reason":
                info[key] = str(value[0])
            else:
                info[key] = value[0].item()
        return info
