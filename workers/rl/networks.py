"""The paper's three networks: MDN actor, mixing network, critic (Methods E)."""

from __future__ import annotations

import math

import torch
from torch import nn

from workers.rl.mixture import MixtureParams

OBS_DIM = 310  # 11 current + 11 previous observation values + 288 range-sensor rays
ACTION_DIM = 2  # steering, torque (both scaled to [-1, 1])


def _layer(n_in: int, n_out: int, std: float) -> nn.Linear:
    # Orthogonal init as in CleanRL: sqrt(2) for ReLU layers, small for the policy heads so
    # that the initial policy is close to mean 0 with the initial variance 1/32.
    layer = nn.Linear(n_in, n_out)
    nn.init.orthogonal_(layer.weight, std)
    nn.init.zeros_(layer.bias)
    return layer


def mlp(n_in: int, hidden: tuple[int, ...], n_out: int, out_std: float) -> nn.Sequential:
    """n_in -> hidden... (ReLU) -> n_out (linear): the shape shared by all three networks."""
    layers: list[nn.Module] = []
    prev = n_in
    for h in hidden:
        layers += [_layer(prev, h, math.sqrt(2.0)), nn.ReLU()]
        prev = h
    layers.append(_layer(prev, n_out, out_std))
    return nn.Sequential(*layers)


class MDNActorCritic(nn.Module):
    """Actor 310 -> 600 -> 600 -> 4K, mixing network -> K (softmax), critic -> 1.

    The actor's outputs are K steering means, K torque means (softsign, in (-1, 1)), then K
    steering and K torque variances through max_variance · sigmoid(3x) (the paper's
    sigmoid(3x)/16 for max_variance = 1/16; these are variances, std = sqrt). With K = 1 (the
    single-Gaussian ablation) there is no mixing network.
    """

    def __init__(
        self,
        obs_dim: int = OBS_DIM,
        action_dim: int = ACTION_DIM,
        n_components: int = 3,
        hidden_sizes: tuple[int, ...] = (600, 600),
        max_variance: float = 1.0 / 16.0,
        min_variance: float = 1e-6,
    ) -> None:
        super().__init__()
        self.obs_dim, self.action_dim, self.n_components = obs_dim, action_dim, n_components
        self.max_variance, self.min_variance = max_variance, min_variance
        self.actor = mlp(obs_dim, hidden_sizes, 2 * n_components * action_dim, 0.01)
        self.mixer = mlp(obs_dim, hidden_sizes, n_components, 0.01) if n_components > 1 else None
        self.critic = mlp(obs_dim, hidden_sizes, 1, 1.0)

    def mixture(self, obs: torch.Tensor) -> MixtureParams:
        # float() keeps the heads and every log-prob in fp32 when the trunk ran under bf16
        # autocast (the update's option): bf16 log-probs make the PPO ratio too coarse.
        out = self.actor(obs).float()
        b, k, a = obs.shape[0], self.n_components, self.action_dim
        half = k * a
        # (B, A, K) -> (B, K, A): outputs are grouped per action dimension, as in the paper.
        mean = nn.functional.softsign(out[:, :half]).view(b, a, k).transpose(1, 2)
        var_raw = out[:, half:].view(b, a, k).transpose(1, 2)
        var = self.max_variance * torch.sigmoid(3.0 * var_raw) + self.min_variance
        if self.mixer is None:
            log_w = torch.zeros(b, 1, dtype=out.dtype, device=out.device)
        else:
            log_w = torch.log_softmax(self.mixer(obs).float(), dim=-1)
        return MixtureParams(log_weights=log_w, mean=mean, var=var)

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        return self.critic(obs).float().squeeze(-1)
