"""What the networks read for a config: the simulator's state, then the intent features.

The simulator's part (310 values, with the road features that are on) is
`workers.sim.observation`; the intent features (`TrainConfig.intent_features`) come from
the reward, not the road (`workers.rewards.intent`), and are appended by
`workers.rl.intent_env.IntentObservation`.
"""

from __future__ import annotations

from typing import Any

from workers.rewards.intent import INTENT_NAMES
from workers.sim.observation import state_names


def input_names(config: Any) -> list[str]:
    """The name of every input in order, for widening a policy to new inputs (a
    checkpoint's config may predate the road and intent options: they are then off)."""
    names = state_names(
        getattr(config, "lookahead_features", False), getattr(config, "curvature_preview", False)
    )
    return names + (list(INTENT_NAMES) if getattr(config, "intent_features", False) else [])


def input_size(config: Any) -> int:
    """Values in a policy's input for a `TrainConfig`."""
    return len(input_names(config))
