"""Drive a policy N rounds on a one-car env and record every step.

The measures against the human are `workers.pipeline.evaluation`'s; this module knows the
env API only.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
import torch

from workers.rl import mixture
from workers.rl.networks import MDNActorCritic

Mode = Literal["deterministic", "stochastic"]
TRACE_KEYS = ("s", "station_in_lap", "D", "V", "steering", "torque", "x", "y", "heading")


def policy_action(
    policy: MDNActorCritic,
    obs: np.ndarray,
    mode: Mode,
    generator: torch.Generator,
    std_scale: mixture.StdScale = 1.0,
) -> np.ndarray:
    """Clipped env actions (n, 2). Deterministic: the mean of the most probable component;
    stochastic: a sample, with every component's standard deviation times `std_scale`."""
    with torch.no_grad():
        params = policy.mixture(torch.from_numpy(np.asarray(obs, dtype=np.float32)))
        if mode == "deterministic":
            a = mixture.mode_action(params)
        else:
            a = mixture.sample(params, generator, std_scale)
    return np.clip(a.numpy(), -1.0, 1.0)


def drive(
    policy: MDNActorCritic,
    env: Any,
    rounds: int,
    mode: Mode = "deterministic",
    seed: int = 0,
    max_attempts: int | None = None,
    start: dict[str, float] | None = None,
    *,
    std_scale: mixture.StdScale = 1.0,
) -> tuple[dict[str, np.ndarray], np.ndarray, dict[str, int], int]:
    """Drive one car until `rounds` rounds are done; a crash ends that attempt and the next
    one starts again from the start (at most `max_attempts`, default `rounds`).
    `std_scale`: stochastic driving with the policy's standard deviations scaled.

    `env` is a one-car BatchedDrivingEnv with max_rounds >= rounds and autoreset disabled.
    Returns the per-step trace, the attempt index of each step, end reasons, rounds done.
    """
    threads = torch.get_num_threads()
    # One car's forward pass is tiny: more threads gain nothing and, on shared cores, cost
    # far more in synchronisation than the pass itself.
    torch.set_num_threads(1)
    try:
        return _drive(policy, env, rounds, mode, seed, max_attempts, start, std_scale)
    finally:
        torch.set_num_threads(threads)


def _drive(
    policy: MDNActorCritic,
    env: Any,
    rounds: int,
    mode: Mode,
    seed: int,
    max_attempts: int | None,
    start: dict[str, float] | None,
    std_scale: mixture.StdScale,
) -> tuple[dict[str, np.ndarray], np.ndarray, dict[str, int], int]:
    gen = torch.Generator().manual_seed(seed)
    attempts = max_attempts or rounds
    trace: dict[str, list[np.ndarray]] = {k: [] for k in TRACE_KEYS}
    attempt_of: list[int] = []
    reasons: dict[str, int] = {}
    done_rounds = 0
    for k in range(attempts):
        if done_rounds >= rounds:
            break
        opts = {"reset_mask": np.ones(1, dtype=bool), **(start or {})}
        obs, _ = env.reset(seed=seed + k, options=opts)
        while True:
            obs, _, term, trunc, info = env.step(policy_action(policy, obs, mode, gen, std_scale))
            rc = int(np.asarray(info["rounds_completed"])[0])
            if done_rounds + rc < rounds or bool(term[0]):
                # The step that completes the last round lands just past the start line:
                # it belongs to no driven round, so it is not recorded.
                for key in TRACE_KEYS:
                    trace[key].append(np.asarray(info[key], dtype=np.float64)[:1])
                attempt_of.append(k)
            if bool(term[0]) or bool(trunc[0]) or done_rounds + rc >= rounds:
                reason = str(np.asarray(info["end_reason"], dtype=object)[0]) or "rounds_completed"
                reasons[reason] = reasons.get(reason, 0) + 1
                done_rounds += rc
                break
    out = {k: np.concatenate(v) if v else np.zeros(0) for k, v in trace.items()}
    return out, np.asarray(attempt_of, dtype=np.int64), reasons, done_rounds


def round_ids(trace: dict[str, np.ndarray], attempt: np.ndarray) -> np.ndarray:
    """One id per driven round: a new round starts where the station wraps or a new
    attempt begins."""
    s = trace["station_in_lap"]
    new = np.ones(len(s), dtype=bool)
    new[1:] = (np.diff(s) < -0.5 * float(np.max(s, initial=1.0))) | (np.diff(attempt) != 0)
    return np.cumsum(new) - 1
