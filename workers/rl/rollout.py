"""Collect a rollout from a batched driving env with the MDN policy.

The env runs with autoreset disabled: the learner resets finished cars itself, so it can
start them with reference state initialisation and still see each final observation (to
bootstrap the value of truncated episodes).
"""

from __future__ import annotations

from collections import Counter, defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from workers.rl import mixture
from workers.rl.batch_size import DynamicBatchSize
from workers.rl.networks import MDNActorCritic

# reset_fn(mask) -> observations of all cars after resetting those in mask (N, obs_dim)
ResetFn = Callable[[np.ndarray], np.ndarray]


@dataclass
class EpisodeTracker:
    """Running per-car episode sums; carried from rollout to rollout."""

    num_envs: int
    returns: np.ndarray = field(init=False)
    lengths: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.returns = np.zeros(self.num_envs)
        self.lengths = np.zeros(self.num_envs, dtype=np.int64)

    def clear(self, mask: np.ndarray | None = None) -> None:
        if mask is None:
            mask = np.ones(self.num_envs, dtype=bool)
        self.returns[mask] = 0.0
        self.lengths[mask] = 0


@dataclass
class Rollout:
    """One batch of transitions, shape (T, N, ...), plus what happened while collecting."""

    obs: np.ndarray
    actions: np.ndarray  # unclipped samples: their log-probs are the ones PPO needs
    logprobs: np.ndarray
    values: np.ndarray
    rewards: np.ndarray  # scaled by reward_scale (what the learner optimises)
    terminated: np.ndarray
    truncated: np.ndarray
    next_values: np.ndarray
    episode_returns: list[float]  # unscaled, of episodes that ended in this rollout
    episode_lengths: list[int]
    episode_rounds: list[int]
    end_reasons: Counter[str]
    term_means: dict[str, float]  # per-step mean of each weighted reward term
    clipped_fraction: float  # fraction of action components outside [-1, 1]

    @property
    def num_transitions(self) -> int:
        return int(self.rewards.size)


def _value(policy: MDNActorCritic, obs: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        return policy.value(torch.from_numpy(np.asarray(obs, dtype=np.float32))).numpy()


def collect_rollout(
    env: Any,
    policy: MDNActorCritic,
    obs: np.ndarray,
    num_steps: int,
    tracker: EpisodeTracker,
    batch: DynamicBatchSize,
    reset_fn: ResetFn,
    generator: torch.Generator,
    reward_scale: float = 1.0,
    stop_on_completed_rounds: bool = False,
) -> tuple[Rollout, np.ndarray]:
    """Step all cars `num_steps` times (fewer if a car completes its rounds and
    `stop_on_completed_rounds`); returns the rollout and the observation to continue from."""
    n = obs.shape[0]
    obs_buf = np.zeros((num_steps, *obs.shape), dtype=np.float32)
    act_buf = np.zeros((num_steps, n, policy.action_dim), dtype=np.float32)
    logp_buf = np.zeros((num_steps, n), dtype=np.float32)
    val_buf = np.zeros((num_steps, n), dtype=np.float64)
    rew_buf = np.zeros((num_steps, n), dtype=np.float64)
    term_buf = np.zeros((num_steps, n), dtype=bool)
    trunc_buf = np.zeros((num_steps, n), dtype=bool)
    final_val: dict[int, np.ndarray] = {}  # step -> V(final obs) for cars truncated there
    ep_returns: list[float] = []
    ep_lengths: list[int] = []
    ep_rounds: list[int] = []
    reasons: Counter[str] = Counter()
    term_sums: dict[str, float] = defaultdict(float)
    clipped = 0
    steps = num_steps
    for t in range(num_steps):
        obs_buf[t] = obs
        with torch.no_grad():
            obs_t = torch.from_numpy(obs_buf[t])
            params = policy.mixture(obs_t)
            action = mixture.sample(params, generator)
            logp = mixture.log_prob(params, action)
            value = policy.value(obs_t)
        a = action.numpy()
        act_buf[t], logp_buf[t], val_buf[t] = a, logp.numpy(), value.numpy()
        clipped += int(np.count_nonzero(np.abs(a) > 1.0))
        # The env gets the clipped command; PPO keeps the unclipped sample and its log-prob.
        next_obs, reward, terminated, truncated, infos = env.step(np.clip(a, -1.0, 1.0))
        reward = np.asarray(reward, dtype=np.float64)
        terminated = np.asarray(terminated, dtype=bool)
        truncated = np.asarray(truncated, dtype=bool)
        rew_buf[t] = reward * reward_scale
        term_buf[t], trunc_buf[t] = terminated, truncated
        for name, values in infos.get("reward_terms", {}).items():
            term_sums[name] += float(np.sum(values))
        tracker.returns += reward
        tracker.lengths += 1
        batch.observe(int(tracker.lengths.max()))
        ended = terminated | truncated
        next_obs = np.asarray(next_obs, dtype=np.float32)
        if ended.any():
            trunc_only = truncated & ~terminated
            if trunc_only.any():
                # Without autoreset, next_obs holds the final observation of finished cars.
                final_val[t] = np.where(trunc_only, _value(policy, next_obs), 0.0)
            end_reason = np.asarray(infos.get("end_reason", np.full(n, "")), dtype=object)
            rounds = np.asarray(infos.get("rounds_completed", np.zeros(n)), dtype=np.int64)
            for i in np.flatnonzero(ended):
                ep_returns.append(float(tracker.returns[i]))
                ep_lengths.append(int(tracker.lengths[i]))
                ep_rounds.append(int(rounds[i]))
                reasons[str(end_reason[i]) or "unknown"] += 1
            tracker.clear(ended)
            next_obs = reset_fn(ended)
        obs = next_obs
        if stop_on_completed_rounds and bool(np.any(trunc_buf[t] & ~term_buf[t])):
            steps = t + 1
            break
    sl = slice(0, steps)
    values = val_buf[sl]
    next_values = np.empty_like(values)
    next_values[:-1] = values[1:]
    next_values[-1] = _value(policy, obs)
    for t, v in final_val.items():
        mask = trunc_buf[t] & ~term_buf[t]
        next_values[t][mask] = v[mask]
    n_trans = steps * n
    rollout = Rollout(
        obs=obs_buf[sl],
        actions=act_buf[sl],
        logprobs=logp_buf[sl],
        values=values,
        rewards=rew_buf[sl],
        terminated=term_buf[sl],
        truncated=trunc_buf[sl],
        next_values=next_values,
        episode_returns=ep_returns,
        episode_lengths=ep_lengths,
        episode_rounds=ep_rounds,
        end_reasons=reasons,
        term_means={k: v / n_trans for k, v in term_sums.items()},
        clipped_fraction=clipped / (n_trans * policy.action_dim),
    )
    return rollout, obs
