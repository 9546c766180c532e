"""Car dynamics: a kinematic bicycle with speed-dependent understeer, drag and a speed cap.

The policy acts at 10 Hz; physics integrates at 50 Hz in between (simulation frequency is
separate from policy frequency, as in highway-env). Steering is a wheel angle command
(±25°) applied at once; torque in [-1, 1] accelerates (> 0) or brakes (< 0).
"""

from __future__ import annotations

import numba as nb
import numpy as np

CAR_LENGTH_M = 4.5
CAR_WIDTH_M = 1.8
WHEELBASE_M = 2.7
MAX_STEER_RAD = np.deg2rad(25.0)
MAX_SPEED_KMH = 100.0
MAX_SPEED_MPS = MAX_SPEED_KMH / 3.6
ACCEL_MAX_MPS2 = 3.5  # full gas at low speed
BRAKE_MAX_MPS2 = 8.0  # full brake
DRAG_PER_M = 0.0012  # aerodynamic drag: a = DRAG_PER_M * v², ~0.9 m/s² at 100 km/h
ROLLING_MPS2 = 0.15  # rolling resistance while moving
# Understeer gradient (s²/m²): the effective wheel angle shrinks as 1 / (1 + K v²), which
# caps lateral acceleration near 8 m/s² at 100 km/h, as a road car that would skid beyond.
UNDERSTEER_S2_PER_M2 = 0.0194

POLICY_FREQUENCY_HZ = 10
SIMULATION_FREQUENCY_HZ = 50
SUBSTEPS = SIMULATION_FREQUENCY_HZ // POLICY_FREQUENCY_HZ
DT_S = 1.0 / SIMULATION_FREQUENCY_HZ


@nb.njit(cache=True)
def integrate(
    x: np.ndarray,
    y: np.ndarray,
    h: np.ndarray,
    v: np.ndarray,
    steer: np.ndarray,
    torque: np.ndarray,
    active: np.ndarray,
    substeps: int,
    dt: float,
    poses: np.ndarray,
    centers: np.ndarray,
    near_m: float,
    near: np.ndarray,
) -> None:
    """Advance every active car by `substeps` physics steps, in place.

    `poses[n, k]` receives (x, y, heading) after substep k, and `near[n, k]` whether the
    car is then within `near_m` of an obstacle center (where a collision query is due).
    """
    near2 = near_m * near_m
    for n in range(x.shape[0]):
        for k in range(substeps):
            near[n, k] = False
        if not active[n]:
            for k in range(substeps):
                poses[n, k, 0], poses[n, k, 1], poses[n, k, 2] = x[n], y[n], h[n]
            continue
        tau = torque[n]
        drive = tau * ACCEL_MAX_MPS2 if tau > 0.0 else tau * BRAKE_MAX_MPS2
        wheel = steer[n] * MAX_STEER_RAD
        for k in range(substeps):
            vn = v[n]
            acc = drive - DRAG_PER_M * vn * vn - (ROLLING_MPS2 if vn > 0.0 else 0.0)
            vn = min(max(vn + acc * dt, 0.0), MAX_SPEED_MPS)
            effective = wheel / (1.0 + UNDERSTEER_S2_PER_M2 * vn * vn)
            h[n] += vn * np.tan(effective) / WHEELBASE_M * dt
            x[n] += vn * np.cos(h[n]) * dt
            y[n] += vn * np.sin(h[n]) * dt
            v[n] = vn
            poses[n, k, 0], poses[n, k, 1], poses[n, k, 2] = x[n], y[n], h[n]
            for j in range(centers.shape[0]):
                dx, dy = x[n] - centers[j, 0], y[n] - centers[j, 1]
                if dx * dx + dy * dy < near2:
                    near[n, k] = True
                    break
