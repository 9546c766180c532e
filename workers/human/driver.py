"""The synthetic driver: turns what it perceives into wheel and pedal commands.

It drives the real simulator through its actions only. Steering aims at a preview point
on the planned lane (pure-pursuit style, with the road's curvature as feed-forward);
pedals track the planned speed. Perception lags by the reaction time, hands are smooth
(first-order lag) and slightly shaky, and the aim point wanders slowly within the lane.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from workers.human.plan import SessionPlan
from workers.human.profiles import Profile
from workers.sim.car import (
    ACCEL_MAX_MPS2,
    DRAG_PER_M,
    MAX_STEER_RAD,
    POLICY_FREQUENCY_HZ,
    ROLLING_MPS2,
    UNDERSTEER_S2_PER_M2,
    WHEELBASE_M,
)
from workers.sim.lag import lag_factor
from workers.sim.track import Track

DT_S = 1.0 / POLICY_FREQUENCY_HZ
SPEED_GAIN_PER_KMH = 0.06  # pedal per km/h of speed error
SPEED_PREVIEW_S = 1.0
PEDAL_SMOOTHING_S = 0.3
MIN_PREVIEW_M = 8.0


class SyntheticDriver:
    def __init__(self, profile: Profile, track: Track, plan: SessionPlan, rng: np.random.Generator):
        self.p = profile
        self.track = track
        self.plan = plan
        self.rng = rng
        self.delay_steps = max(round(profile.reaction_s / DT_S), 0)
        self.percepts: deque[tuple[float, float, float, float]] = deque(maxlen=self.delay_steps + 1)
        self.commands: deque[float] = deque(maxlen=self.delay_steps)
        self.steer = 0.0
        self.torque = 0.0
        self.wander = 0.0
        self.tremor = 0.0

    def act(self, info: dict) -> np.ndarray:
        """The command for this step, from the state perceived `reaction_s` ago."""
        self.percepts.append((info["s"], info["D"], info["rel_heading"], info["V"]))
        s, d, rel, v_kmh = self.percepts[0]
        v = v_kmh / 3.6
        # A person knows what their hands did since: roll the stale percept forward with
        # the commands already given (an internal model), as drivers compensate delay.
        pending = len(self.percepts) - 1
        for past in list(self.commands)[len(self.commands) - pending :]:
            yaw = v * np.tan(past * MAX_STEER_RAD / (1 + UNDERSTEER_S2_PER_M2 * v * v))
            rel += (yaw / WHEELBASE_M - v * float(self.track.curvature(s))) * DT_S
            d -= v * np.sin(rel) * DT_S
            s += v * DT_S
        s_now = s

        # Slow wander of the aim point (Ornstein-Uhlenbeck): a person's lane keeping.
        a = DT_S / self.p.wander_time_s
        self.wander += -a * self.wander + self.p.wander_m * np.sqrt(2 * a) * self.rng.normal()

        preview = max(MIN_PREVIEW_M, v * self.p.preview_s)
        aim_d, _ = self.plan.at(s_now + preview)
        # Lateral position the car would reach at the preview distance on its heading;
        # heading left of the road (rel > 0) moves toward negative D.
        predicted = d - preview * np.sin(rel)
        error = aim_d + self.wander - predicted
        curvature = float(self.track.curvature(s_now + 0.5 * preview)) - 2.0 * error / preview**2
        wheel = np.arctan(WHEELBASE_M * curvature) * (1.0 + UNDERSTEER_S2_PER_M2 * v * v)
        command = wheel / MAX_STEER_RAD
        alpha = lag_factor(self.p.steer_smoothing_s)
        self.tremor = 0.7 * self.tremor + self.p.steer_noise * self.rng.normal()
        self.steer += alpha * (command - self.steer)
        steer = float(np.clip(self.steer + self.tremor, -1.0, 1.0))
        self.commands.append(steer)

        _, aim_v = self.plan.at(s_now + v * SPEED_PREVIEW_S)
        hold = (DRAG_PER_M * v * v + ROLLING_MPS2) / ACCEL_MAX_MPS2
        pedal = hold + SPEED_GAIN_PER_KMH * (aim_v - v_kmh)
        pedal += self.p.pedal_noise * self.rng.normal()
        beta = lag_factor(PEDAL_SMOOTHING_S)
        self.torque += beta * (float(np.clip(pedal, -1.0, 1.0)) - self.torque)
        return np.array([steer, self.torque])
