"""A Gaussian mixture over actions with diagonal covariances: log-prob, sampling, entropy.

log π(a) = logsumexp_k( log α_k + Σ_d log N(a_d; μ_kd, σ²_kd) ), computed in log space so
that a component far from `a` underflows harmlessly.

Entropy: a mixture of Gaussians has no closed-form entropy, and torch's
`MixtureSameFamily.entropy()` is not implemented. We use the pairwise-distance estimator of
Kolchinsky & Tracey (2017) with the Bhattacharyya distance:

    Ĥ = Σ_i α_i H(N_i) − Σ_i α_i log Σ_j α_j exp(−BD(N_i, N_j))

It is a lower bound on the true entropy, is exact for one component and for identical
components, approaches Σ α_i H(N_i) + H(α) for well separated ones, and is differentiable
in all parameters (the sample estimate −log π(a) at stored actions has zero expected
gradient in PPO, so it cannot work as a bonus). Replacing BD by the KL divergence gives the
matching upper bound, `entropy_upper_bound`; the tests check Ĥ ≤ Monte Carlo ≤ upper bound.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

LOG_2PI = math.log(2.0 * math.pi)


@dataclass
class MixtureParams:
    """Batch of mixtures: log weights (B, K), means (B, K, A), variances (B, K, A)."""

    log_weights: torch.Tensor
    mean: torch.Tensor
    var: torch.Tensor

    @property
    def weights(self) -> torch.Tensor:
        return self.log_weights.exp()


def component_log_prob(p: MixtureParams, actions: torch.Tensor) -> torch.Tensor:
    """log N(a; μ_k, diag σ²_k) for each component: (B, K)."""
    diff = actions.unsqueeze(-2) - p.mean
    return -0.5 * (diff.pow(2) / p.var + p.var.log() + LOG_2PI).sum(-1)


def log_prob(p: MixtureParams, actions: torch.Tensor) -> torch.Tensor:
    """log π(a) of the mixture: (B,). `actions` are the unclipped samples."""
    return torch.logsumexp(p.log_weights + component_log_prob(p, actions), dim=-1)


def component_entropy(p: MixtureParams) -> torch.Tensor:
    """Differential entropy of each diagonal Gaussian: ½ Σ_d log(2πe σ²_d), (B, K)."""
    return 0.5 * (p.var.log() + LOG_2PI + 1.0).sum(-1)


def _pairwise_bhattacharyya(p: MixtureParams) -> torch.Tensor:
    """BD(N_i, N_j) for diagonal Gaussians: (B, K, K)."""
    mi, mj = p.mean.unsqueeze(-2), p.mean.unsqueeze(-3)
    vi, vj = p.var.unsqueeze(-2), p.var.unsqueeze(-3)
    vbar = 0.5 * (vi + vj)
    return (0.125 * (mi - mj).pow(2) / vbar + 0.5 * (vbar.log() - 0.5 * (vi.log() + vj.log()))).sum(
        -1
    )


def _pairwise_kl(p: MixtureParams) -> torch.Tensor:
    """KL(N_i ‖ N_j) for diagonal Gaussians: (B, K, K)."""
    mi, mj = p.mean.unsqueeze(-2), p.mean.unsqueeze(-3)
    vi, vj = p.var.unsqueeze(-2), p.var.unsqueeze(-3)
    return (0.5 * (vj.log() - vi.log()) + (vi + (mi - mj).pow(2)) / (2.0 * vj) - 0.5).sum(-1)


def _pairwise_estimate(p: MixtureParams, dist: torch.Tensor) -> torch.Tensor:
    w = p.weights
    inner = torch.logsumexp(p.log_weights.unsqueeze(-2) - dist, dim=-1)  # (B, K) over j
    return (w * component_entropy(p)).sum(-1) - (w * inner).sum(-1)


def entropy(p: MixtureParams) -> torch.Tensor:
    """The entropy estimate used by PPO's bonus: the Bhattacharyya lower bound, (B,)."""
    return _pairwise_estimate(p, _pairwise_bhattacharyya(p))


def entropy_upper_bound(p: MixtureParams) -> torch.Tensor:
    """The KL pairwise estimate, an upper bound on the mixture entropy, (B,)."""
    return _pairwise_estimate(p, _pairwise_kl(p))


# One factor for every action dimension, or one per dimension (steering, torque).
StdScale = float | tuple[float, ...]


def sample(
    p: MixtureParams, generator: torch.Generator | None = None, std_scale: StdScale = 1.0
) -> torch.Tensor:
    """Unclipped samples (B, A): a component k ~ α, then a ~ N(μ_k, (std_scale σ_k)²);
    `std_scale` is one factor or one per action dimension."""
    k = torch.multinomial(p.weights, 1, generator=generator).squeeze(-1)
    idx = k.view(-1, 1, 1).expand(-1, 1, p.mean.shape[-1])
    mu = p.mean.gather(1, idx).squeeze(1)
    scale = torch.as_tensor(std_scale, dtype=mu.dtype, device=mu.device)
    std = p.var.gather(1, idx).squeeze(1).sqrt() * scale
    eps = torch.randn(mu.shape, generator=generator, dtype=mu.dtype, device=mu.device)
    return mu + std * eps


def mode_action(p: MixtureParams) -> torch.Tensor:
    """Deterministic driving: the mean of the most probable component, (B, A)."""
    k = p.log_weights.argmax(-1)
    idx = k.view(-1, 1, 1).expand(-1, 1, p.mean.shape[-1])
    return p.mean.gather(1, idx).squeeze(1)
