"""Reward terms: one function each, returning an unweighted, signed value per car.

The weight comes from `RewardConfig.weights`; penalties return negative values so that
every weight is positive. Add a term by writing one function here, registering it in
`TERMS`, and giving it a weight in the config.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from workers.errors import UserError
from workers.sim.car import ACCEL_MAX_MPS2, DRAG_PER_M, MAX_SPEED_KMH, ROLLING_MPS2

# The car is "at the cap" when the simulator's clamp held it there this step; it clamps to
# exactly MAX_SPEED_KMH, the margin only absorbs float rounding.
AT_CAP_MARGIN_KMH = 0.05
# Below this σ (m) the band term would weigh a centimetre like a lane: no fit so far has
# gone under it (the expert's settled lanes reach 0.07 m).
BAND_SIGMA_FLOOR_M = 0.05


@dataclass
class TermInputs:
    """What a term may look at for one step of n cars (all arrays of shape (n,))."""

    speed_kmh: np.ndarray  # agent speed V_a
    track_position_m: np.ndarray  # agent track position D_a
    steering: np.ndarray  # scaled command applied this step, in [-1, 1]
    torque: np.ndarray
    prev_steering: np.ndarray
    prev_torque: np.ndarray
    ref_speed_kmh: np.ndarray  # V_h at the agent's station (GP mean or this episode's sample)
    ref_track_position_m: np.ndarray  # D_h at the agent's station
    # |V_h - V_a| of the car's previous step in this episode (NaN on an episode's first step)
    prev_speed_error_kmh: np.ndarray | None = None
    # the expert's σ of D at the agent's station (the band's half-width / 2.576)
    ref_track_position_std_m: np.ndarray | None = None


def speed_match(x: TermInputs) -> np.ndarray:
    """V_h - |V_h - V_a| (km/h): largest (V_h) at the human speed, negative above 2 V_h."""
    return x.ref_speed_kmh - np.abs(x.ref_speed_kmh - x.speed_kmh)


def track_position_match(x: TermInputs) -> np.ndarray:
    """-|D_h - D_a| (m); with c1 = 20 the worst case, two lane widths off, is -240."""
    return -np.abs(x.ref_track_position_m - x.track_position_m)


def track_position_in_band(x: TermInputs) -> np.ndarray:
    """-|D_h - D_a| / σ_D(s): the track-position error in units of the expert's own spread.

    `track_position_match` charges a metre the same everywhere, while the measure it should
    serve, D in the heteroscedastic band, allows ±0.3 m on a settled lane and ±2 m through a
    lane change: the agents lose 76-96 % of their D misses on the settled lanes (README,
    "Where D misses"). This term charges an error by how far out of the expert's band it is,
    so that grip on a settled lane pays most.
    """
    if x.ref_track_position_std_m is None:
        raise UserError(
            "track_position_in_band needs the expert's σ of D; build the reward from "
            "HumanReference.paths(mode), which carries it"
        )
    sigma = np.maximum(x.ref_track_position_std_m, BAND_SIGMA_FLOOR_M)
    return -np.abs(x.ref_track_position_m - x.track_position_m) / sigma


def steering_smoothness(x: TermInputs) -> np.ndarray:
    """-|ψ_t - ψ_t-1| of the scaled steering command (no human data involved)."""
    return -np.abs(x.steering - x.prev_steering)


def torque_smoothness(x: TermInputs) -> np.ndarray:
    """-|τ_t - τ_t-1| of the scaled torque command (no human data involved)."""
    return -np.abs(x.torque - x.prev_torque)


def hold_torque(speed_kmh: np.ndarray) -> np.ndarray:
    """The torque that holds a speed against drag and rolling resistance (workers.sim.car)."""
    v = np.asarray(speed_kmh, dtype=np.float64) / 3.6
    return (DRAG_PER_M * v * v + ROLLING_MPS2) / ACCEL_MAX_MPS2


def cap_excess_torque(x: TermInputs) -> np.ndarray:
    """-(τ - τ_hold) where the speed cap absorbed the torque beyond what holds 100 km/h.

    At the cap every torque between τ_hold (≈ 0.31) and 1 gives the same next state, so no
    other term tells the learner that less throttle would do: the speed term's slope is flat
    there and the car stays at the cap (measured in the README's learning section). This term
    restores the slope; below the cap it is zero, so it never rewards a speed.
    """
    at_cap = x.speed_kmh >= MAX_SPEED_KMH - AT_CAP_MARGIN_KMH
    excess = np.clip(x.torque - hold_torque(x.speed_kmh), 0.0, None)
    return -np.where(at_cap, excess, 0.0)


def speed_error_decrease(x: TermInputs) -> np.ndarray:
    """|e_t-1| - |e_t| with e = V_h - V_a (km/h): how much closer to the human speed this
    step brought the car; 0 on an episode's first step.

    Potential-based shaping (Ng, Harada & Russell 1999) with Φ = -|V_h - V_a| and γ = 1: over
    an episode it sums to |e_0| - |e_T|, so it cannot pay for a speed, only for getting closer
    to the human's. What it changes is when the learner hears about the torque: the speed
    term rewards a torque only through the speed it makes over the next seconds, a signal
    that the noise of the other terms drowns (the agent settles at the cap, README), while
    this term answers in the same step.
    """
    err = np.abs(x.ref_speed_kmh - x.speed_kmh)
    if x.prev_speed_error_kmh is None:
        return np.zeros_like(err)
    return np.where(np.isnan(x.prev_speed_error_kmh), 0.0, x.prev_speed_error_kmh - err)


TERMS: dict[str, Callable[[TermInputs], np.ndarray]] = {
    "speed_match": speed_match,
    "track_position_match": track_position_match,
    "track_position_in_band": track_position_in_band,
    "steering_smoothness": steering_smoothness,
    "torque_smoothness": torque_smoothness,
    "cap_excess_torque": cap_excess_torque,
    "speed_error_decrease": speed_error_decrease,
}
