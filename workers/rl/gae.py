"""Generalised advantage estimation (Schulman et al. 2016) with truncation done right."""

from __future__ import annotations

import numpy as np


def compute_gae(
    rewards: np.ndarray,
    values: np.ndarray,
    next_values: np.ndarray,
    terminated: np.ndarray,
    truncated: np.ndarray,
    gamma: float,
    gae_lambda: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Advantages and returns for a rollout of shape (T, N).

    next_values[t] is V of the state reached by step t: V(s_{t+1}) while the episode runs,
    V(final observation) when the episode was truncated at t (two rounds done, or the
    rollout or a checkpoint cut it), anything when it terminated at t (masked here).
    Terminal steps bootstrap nothing; truncated ones bootstrap their final state, and
    neither lets the advantage of the next episode leak back.

        δ_t = r_t + γ (1 − term_t) V_next_t − V_t
        A_t = δ_t + γ λ (1 − done_t) A_{t+1}
    """
    t_len = rewards.shape[0]
    not_term = 1.0 - terminated.astype(np.float64)
    not_done = 1.0 - (terminated | truncated).astype(np.float64)
    deltas = rewards + gamma * not_term * next_values - values
    adv = np.zeros_like(deltas, dtype=np.float64)
    last = np.zeros(deltas.shape[1:], dtype=np.float64)
    for t in reversed(range(t_len)):
        last = deltas[t] + gamma * gae_lambda * not_done[t] * last
        adv[t] = last
    return adv, adv + values
