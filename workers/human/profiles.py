"""Participant profiles of the synthetic driver model: steadiness and style.

The default set mirrors the paper's experiment: four participants, two of whom had
trouble keeping the car in the lane. Every number here is a property of a person
(reaction time, how far ahead they look, how much they wander); the round-to-round
spreads make each lap differ, which is what the stochastic reward learns from.
"""

from __future__ import annotations

from dataclasses import dataclass

from workers.errors import UserError


@dataclass(frozen=True)
class Profile:
    name: str
    reaction_s: float  # delay between seeing and acting
    preview_s: float  # look-ahead time of the steering preview point
    cruise_kmh: float  # preferred speed on a free straight road (limit 100 km/h)
    cruise_spread_kmh: float  # round-to-round spread of the preferred speed
    lateral_accel_mps2: float  # comfortable lateral acceleration in curves
    lane_bias_m: float  # habitual offset from the lane center (+ right)
    wander_m: float  # lane-keeping wander (std of a slow random drift of the aim point)
    wander_time_s: float  # correlation time of that drift
    change_ahead_m: float  # mean distance before a barricade at which the lane change starts
    change_ahead_spread_m: float  # its round-to-round (and barricade-to-barricade) spread
    change_duration_s: float  # how long a lane change takes
    return_after_m: float  # distance past a barricade before returning to the right lane
    obstacle_slowdown_kmh: float  # speed given up while passing a barricade
    steer_smoothing_s: float  # time constant of hands on the wheel
    steer_noise: float  # std of the steering tremor (scaled units)
    pedal_noise: float  # std of the pedal tremor (scaled units)


STEADY = Profile(
    name="participant-1",
    reaction_s=0.2,
    preview_s=1.3,
    cruise_kmh=92.0,
    cruise_spread_kmh=2.5,
    lateral_accel_mps2=2.6,
    lane_bias_m=0.15,
    wander_m=0.12,
    wander_time_s=4.0,
    change_ahead_m=120.0,
    change_ahead_spread_m=12.0,
    change_duration_s=3.0,
    return_after_m=25.0,
    obstacle_slowdown_kmh=8.0,
    steer_smoothing_s=0.15,
    steer_noise=0.004,
    pedal_noise=0.03,
)

DEFAULT_PROFILES: tuple[Profile, ...] = (
    STEADY,
    Profile(
        name="participant-2",
        reaction_s=0.25,
        preview_s=1.2,
        cruise_kmh=96.0,
        cruise_spread_kmh=3.0,
        lateral_accel_mps2=3.0,
        lane_bias_m=-0.1,
        wander_m=0.25,
        wander_time_s=3.0,
        change_ahead_m=100.0,
        change_ahead_spread_m=15.0,
        change_duration_s=2.6,
        return_after_m=20.0,
        obstacle_slowdown_kmh=5.0,
        steer_smoothing_s=0.15,
        steer_noise=0.006,
        pedal_noise=0.04,
    ),
    # The two unsteady participants: late, wandering, with a shaky hand.
    Profile(
        name="participant-3",
        reaction_s=0.35,
        preview_s=0.9,
        cruise_kmh=85.0,
        cruise_spread_kmh=5.0,
        lateral_accel_mps2=2.4,
        lane_bias_m=0.3,
        wander_m=0.5,
        wander_time_s=2.5,
        change_ahead_m=140.0,
        change_ahead_spread_m=25.0,
        change_duration_s=3.4,
        return_after_m=35.0,
        obstacle_slowdown_kmh=12.0,
        steer_smoothing_s=0.25,
        steer_noise=0.015,
        pedal_noise=0.08,
    ),
    Profile(
        name="participant-4",
        reaction_s=0.3,
        preview_s=1.0,
        cruise_kmh=98.0,
        cruise_spread_kmh=4.0,
        lateral_accel_mps2=3.2,
        lane_bias_m=-0.3,
        wander_m=0.45,
        wander_time_s=2.0,
        change_ahead_m=90.0,
        change_ahead_spread_m=25.0,
        change_duration_s=2.5,
        return_after_m=18.0,
        obstacle_slowdown_kmh=4.0,
        steer_smoothing_s=0.2,
        steer_noise=0.012,
        pedal_noise=0.07,
    ),
)


# The paper's experiment, the default of every demo session (CLI, job, first start).
SESSION_PARTICIPANTS = len(DEFAULT_PROFILES)
SESSION_PRACTICE_ROUNDS = 2  # familiarisation rounds first, left out of fits
SESSION_ROUNDS = 8  # recorded rounds per participant


def get_profiles(count: int) -> tuple[Profile, ...]:
    if not 1 <= count <= len(DEFAULT_PROFILES):
        raise UserError(f"participants must be between 1 and {len(DEFAULT_PROFILES)}")
    return DEFAULT_PROFILES[:count]
