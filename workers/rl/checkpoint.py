"""Checkpoints: everything needed to resume a run exactly, or to drive with the policy.

Format (a dict written with torch.save, loaded with weights_only=False):
    format        "drivelab.ppo_mdn/1"
    config        TrainConfig.to_dict()
    model         MDNActorCritic state_dict
    optimizer     Adam state_dict (absent in an exported, policy-only checkpoint)
    batch_size    DynamicBatchSize.state_dict() (B, MB, max_length)
    rng           numpy bit-generator state, torch sampling-generator state, torch global state
    global_step   env transitions so far;   update: updates done;   elapsed_s: training time
    episodes      episodes finished so far
    human_band    the expert's GP means and σ on the grid (evaluation needs no GP refit)
    meta          free-form strings: command, seed, git commit, date
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from workers.errors import UserError
from workers.rl.config import TrainConfig
from workers.rl.inputs import input_size
from workers.rl.networks import MDNActorCritic

FORMAT = "drivelab.ppo_mdn/1"


def policy_from_config(config: TrainConfig) -> MDNActorCritic:
    """The networks a config trains; the input is the env's state (310, + 7 with the
    look-ahead features, + 6 with the curvature preview, + 10 with the intent features; a
    checkpoint without those fields has none: `workers.rl.inputs`)."""
    return MDNActorCritic(
        obs_dim=input_size(config),
        n_components=config.n_components,
        hidden_sizes=config.hidden_sizes,
        max_variance=config.max_variance,
        min_variance=config.min_variance,
    )


def save_checkpoint(path: str | Path, state: dict[str, Any]) -> Path:
    """Write atomically (temp file + rename): a killed job never leaves half a checkpoint."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save({"format": FORMAT, **state}, tmp)
    tmp.replace(path)
    return path


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    path = Path(path)
    if not path.is_file():
        raise UserError(f"no checkpoint at {path}; pass the path of a .pt file that train wrote")
    state = torch.load(path, map_location="cpu", weights_only=False)
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise UserError(f"{path} is not a drivelab PPO checkpoint (format {FORMAT})")
    return state


def load_policy(path: str | Path) -> tuple[MDNActorCritic, TrainConfig, dict[str, Any]]:
    """The policy of a checkpoint, in eval mode, with its config and the raw state."""
    state = load_checkpoint(path)
    config = TrainConfig.from_dict(state["config"])
    # Built without initialising the weights (the orthogonal init of 600-wide layers costs
    # seconds), then given the checkpoint's tensors.
    with torch.device("meta"):
        policy = policy_from_config(config)
    policy.load_state_dict(state["model"], assign=True)
    policy.eval()
    return policy, config, state


def export_policy(src: str | Path, dst: str | Path, meta: dict[str, str] | None = None) -> Path:
    """A small checkpoint for shipping: weights, config, band and meta; no optimiser state."""
    state = load_checkpoint(src)
    slim = {k: v for k, v in state.items() if k not in ("optimizer", "rng", "format")}
    slim["model"] = {k: v.clone() for k, v in state["model"].items()}
    slim["meta"] = {**state.get("meta", {}), **(meta or {})}
    return save_checkpoint(dst, slim)


def rng_state(np_rng: np.random.Generator, gen: torch.Generator) -> dict[str, Any]:
    return {
        "numpy": np_rng.bit_generator.state,
        "torch_sampling": gen.get_state(),
        "torch_global": torch.get_rng_state(),
    }


def restore_rng(state: dict[str, Any], np_rng: np.random.Generator, gen: torch.Generator) -> None:
    np_rng.bit_generator.state = state["numpy"]
    gen.set_state(state["torch_sampling"])
    torch.set_rng_state(state["torch_global"])
