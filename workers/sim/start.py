"""Start states from reset options: the default start, a given state, or a random one."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from workers.sim.core import DEFAULT_START_SPEED_KMH, StartState
from workers.sim.track import RIGHT_LANE_CENTER_M, Track

START_KEYS = ("station_m", "track_position_m", "speed_kmh", "heading_rad")
OPTION_KEYS = (*START_KEYS, "random_start", "reset_mask")
# The paper's U(30, 90) km/h: random starts here, reference state initialisation in rl.
START_SPEED_RANGE_KMH = (30.0, 90.0)
RANDOM_CLEARANCE_M = 15.0  # a random start keeps this far from barricades in its lane


def start_from_options(
    options: dict[str, Any] | None,
    n: int,
    rng: np.random.Generator,
    track: Track,
    clearance: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
) -> StartState:
    """Broadcast the start options to n cars; missing values take the defaults.

    `random_start=True` draws the station uniformly on the lap and the speed from
    U(30, 90) km/h, in the right lane, redrawing stations closer than 15 m to a
    barricade of that lane (`clearance(stations, D)` gives that distance); explicit
    values still win over random ones.
    """
    options = dict(options or {})
    unknown = sorted(set(options) - set(OPTION_KEYS))
    if unknown:
        raise ValueError(f"unknown reset option(s) {unknown}; valid: {', '.join(OPTION_KEYS)}")
    defaults = {
        "station_m": 0.0,
        "track_position_m": RIGHT_LANE_CENTER_M,
        "speed_kmh": DEFAULT_START_SPEED_KMH,
        "heading_rad": 0.0,
    }
    if options.get("random_start"):
        stations = rng.uniform(0.0, track.length_m, size=n)
        lane = np.full(n, RIGHT_LANE_CENTER_M)
        if clearance is not None:
            for _ in range(1000):
                bad = clearance(stations, lane) < RANDOM_CLEARANCE_M
                if not bad.any():
                    break
                stations[bad] = rng.uniform(0.0, track.length_m, size=int(bad.sum()))
        defaults["station_m"] = stations
        defaults["speed_kmh"] = rng.uniform(*START_SPEED_RANGE_KMH, size=n)
    values = {}
    for key in START_KEYS:
        raw = options.get(key, defaults[key])
        try:
            arr = np.broadcast_to(np.asarray(raw, dtype=np.float64), (n,)).copy()
        except (TypeError, ValueError) as exc:
            raise ValueError(f"reset option {key} must be a number or {n} numbers: {exc}") from None
        values[key] = arr
    return StartState(**values)
