"""The PPO update (clipped surrogate, value loss, entropy bonus), CleanRL-style."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np
import torch
from torch import nn

from workers.rl import mixture
from workers.rl.networks import MDNActorCritic


@dataclass
class PPOBatch:
    """Flattened rollout tensors, one row per transition."""

    obs: torch.Tensor
    actions: torch.Tensor
    logprobs: torch.Tensor
    advantages: torch.Tensor
    returns: torch.Tensor
    values: torch.Tensor

    def __len__(self) -> int:
        return int(self.obs.shape[0])


@dataclass(frozen=True)
class PPOHyper:
    """What the update reads of the training config. No defaults here: TrainConfig owns
    every value (`PPOHyper.from_config`)."""

    update_epochs: int
    minibatch_size: int
    clip_coef: float
    clip_vloss: bool
    norm_adv: bool
    ent_coef: float
    vf_coef: float
    max_grad_norm: float
    target_kl: float | None
    bf16_autocast: bool  # bf16 trunk; heads and log-probs stay fp32

    @classmethod
    def from_config(cls, config: Any) -> PPOHyper:
        return cls(**{f.name: getattr(config, f.name) for f in fields(cls)})


def explained_variance(y_pred: np.ndarray, y_true: np.ndarray) -> float:
    var_y = float(np.var(y_true))
    return float("nan") if var_y == 0 else 1.0 - float(np.var(y_true - y_pred)) / var_y


def _clip_grads(policy: MDNActorCritic, max_norm: float) -> float:
    # The three networks are separate, so clip each on its own: the critic's gradients are
    # orders of magnitude larger (returns of hundreds) and would otherwise scale the
    # policy's gradient to nothing under one global norm.
    norms = []
    for net in (policy.actor, policy.mixer, policy.critic):
        if net is not None:
            norms.append(float(nn.utils.clip_grad_norm_(net.parameters(), max_norm)))
    return float(np.sqrt(np.sum(np.square(norms))))


def ppo_update(
    policy: MDNActorCritic,
    optimizer: torch.optim.Optimizer,
    data: PPOBatch,
    hp: PPOHyper,
    generator: torch.Generator,
) -> dict[str, float]:
    """update_epochs passes over `data` in shuffled minibatches; returns CleanRL metrics."""
    b = len(data)
    clipfracs: list[float] = []
    stats: dict[str, list[float]] = {
        k: [] for k in ("policy", "value", "entropy", "old_approx_kl", "approx_kl", "grad_norm")
    }
    stopped_early = False
    skipped = 0
    for _epoch in range(hp.update_epochs):
        perm = torch.randperm(b, generator=generator)
        for start in range(0, b, hp.minibatch_size):
            idx = perm[start : start + hp.minibatch_size]
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=hp.bf16_autocast):
                params = policy.mixture(data.obs[idx])
                new_value = policy.value(data.obs[idx])
            new_logp = mixture.log_prob(params, data.actions[idx])
            ent = mixture.entropy(params)
            logratio = new_logp - data.logprobs[idx]
            ratio = logratio.exp()
            with torch.no_grad():
                old_approx_kl = (-logratio).mean()
                approx_kl = ((ratio - 1.0) - logratio).mean()
                clipfracs.append(float(((ratio - 1.0).abs() > hp.clip_coef).float().mean()))
            adv = data.advantages[idx]
            if hp.norm_adv and adv.numel() > 1:
                adv = (adv - adv.mean()) / (adv.std() + 1e-8)
            pg_loss = torch.max(
                -adv * ratio, -adv * ratio.clamp(1.0 - hp.clip_coef, 1.0 + hp.clip_coef)
            ).mean()
            ret = data.returns[idx]
            if hp.clip_vloss:
                v_clipped = data.values[idx] + (new_value - data.values[idx]).clamp(
                    -hp.clip_coef, hp.clip_coef
                )
                v_loss = 0.5 * torch.max((new_value - ret) ** 2, (v_clipped - ret) ** 2).mean()
            else:
                v_loss = 0.5 * ((new_value - ret) ** 2).mean()
            ent_loss = ent.mean()
            loss = pg_loss - hp.ent_coef * ent_loss + hp.vf_coef * v_loss
            if not torch.isfinite(loss):
                # A non-finite loss (an exploding ratio) would poison Adam's moments and
                # every later update: skip this minibatch and count it.
                skipped += 1
                continue
            optimizer.zero_grad()
            loss.backward()
            stats["grad_norm"].append(_clip_grads(policy, hp.max_grad_norm))
            optimizer.step()
            stats["policy"].append(pg_loss.item())
            stats["value"].append(v_loss.item())
            stats["entropy"].append(ent_loss.item())
            stats["old_approx_kl"].append(old_approx_kl.item())
            stats["approx_kl"].append(approx_kl.item())
        if (
            hp.target_kl is not None
            and stats["approx_kl"]
            and stats["approx_kl"][-1] > hp.target_kl
        ):
            stopped_early = True
            break
    ev = explained_variance(data.values.numpy(), data.returns.numpy())
    # Loss values are the means over the last epoch's minibatches (what CleanRL logs is the
    # last minibatch; the mean is less noisy).
    n_last = max(1, -(-b // hp.minibatch_size))
    out = {
        f"losses/{k}": float(np.mean(v[-n_last:])) if v else float("nan")
        for k, v in stats.items()
        if k != "grad_norm"
    }
    out["losses/clipfrac"] = float(np.mean(clipfracs))
    out["losses/explained_variance"] = ev
    out["losses/grad_norm"] = float(np.mean(stats["grad_norm"])) if stats["grad_norm"] else 0.0
    out["losses/early_stop"] = float(stopped_early)
    out["losses/skipped_minibatches"] = float(skipped)
    return out
