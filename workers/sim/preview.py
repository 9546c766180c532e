"""The road's curvature just ahead of the car: what a driver sees of the next bend.

The rays (`workers.sim.sensor`) already hit both road edges out to the sensor range, so a
bend ahead is in the state, but spread over 288 distances from which a policy must infer
it. These optional values (`SimCore(curvature_preview=True)`) give it plainly: the
centerline's curvature at six stations from the car's own to 250 m ahead, appended after
the 310 values of `workers.sim.observation` (and after the look-ahead values when those
are on).

| idx | name | range | scaled |
|---|---|---|---|
| 0-5 | curvature at 0, 50, 100, 150, 200, 250 m ahead (+ bends left) | ±1/90 1/m | [-1, 1] |

Why these stations: the car understeers (`workers.sim.car`), so a 120 m bend at 80 km/h
needs more steering than any bend of `paper` asks for, and braking from 85 to 60 km/h
takes about 50 m at a moderate 3 m/s²; 250 m covers that with time to spare at the cap.
Curvature is multiplied by 90 m (the sharpest named bend reads ±1), as in
`workers.sim.lookahead`.
"""

from __future__ import annotations

import numpy as np

from workers.sim.lookahead import scaled_curvature
from workers.sim.track import Track

PREVIEW_OFFSETS_M = np.array([0.0, 50.0, 100.0, 150.0, 200.0, 250.0])  # ahead of the car
PREVIEW_SIZE = len(PREVIEW_OFFSETS_M)
PREVIEW_NAMES: tuple[str, ...] = tuple(f"curvature_preview_{int(o)}m" for o in PREVIEW_OFFSETS_M)
PREVIEW_LOW = -np.ones(PREVIEW_SIZE, dtype=np.float32)
PREVIEW_HIGH = np.ones(PREVIEW_SIZE, dtype=np.float32)


def curvature_preview(track: Track, stations_m: np.ndarray) -> np.ndarray:
    """(n, PREVIEW_SIZE) scaled curvatures ahead of cars at `stations_m` (in the lap)."""
    s = np.asarray(stations_m, dtype=np.float64)
    return scaled_curvature(track, s[:, None] + PREVIEW_OFFSETS_M[None, :])
