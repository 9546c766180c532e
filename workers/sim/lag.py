"""A first-order lag at the policy's step: how a hand, a foot or an actuator follows a command.

Each 0.1 s step closes `lag_factor(lag_s)` of the gap between the command and where the
output is (`out += factor * (command - out)`). The synthetic driver's hands and foot
(`workers.human.driver`) and the learner's pedal lag (`workers.rl.pedal_lag`) share it, so
the agent's lagged pedal is the driver's own filter, not a copy of it.
"""

from __future__ import annotations

from workers.sim.car import POLICY_FREQUENCY_HZ

STEP_S = 1.0 / POLICY_FREQUENCY_HZ


def lag_factor(lag_s: float) -> float:
    """The share of the gap between command and output that one policy step closes: 1 for
    no lag, less for a longer time constant `lag_s` (s)."""
    if lag_s < 0:
        raise ValueError(f"a lag is 0 s (none) or more, got {lag_s}")
    return STEP_S / (lag_s + STEP_S)
