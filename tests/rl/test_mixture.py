"""The mixture's log-probability, entropy estimate, sampling and deterministic action."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from workers.rl import mixture
from workers.rl.mixture import MixtureParams
from workers.rl.networks import MDNActorCritic


def _params(seed: int = 0, b: int = 5, k: int = 3) -> MixtureParams:
    g = torch.Generator().manual_seed(seed)
    w = torch.softmax(torch.randn(b, k, generator=g, dtype=torch.float64), -1)
    mean = torch.rand(b, k, 2, generator=g, dtype=torch.float64) * 2 - 1
    var = torch.rand(b, k, 2, generator=g, dtype=torch.float64) / 16 + 1e-3
    return MixtureParams(w.log(), mean, var)


def test_log_prob_matches_the_direct_formula() -> None:
    p = _params()
    a = torch.rand(5, 2, dtype=torch.float64) * 3 - 1.5  # includes actions outside [-1, 1]
    got = mixture.log_prob(p, a).numpy()
    w, mu, var, x = p.weights.numpy(), p.mean.numpy(), p.var.numpy(), a.numpy()
    for i in range(5):
        dens = 0.0
        for k in range(3):
            comp = 1.0
            for d in range(2):
                comp *= math.exp(-((x[i, d] - mu[i, k, d]) ** 2) / (2 * var[i, k, d])) / math.sqrt(
                    2 * math.pi * var[i, k, d]
                )
            dens += w[i, k] * comp
        assert got[i] == pytest.approx(math.log(dens), rel=1e-10)


def test_log_prob_stays_finite_far_from_every_component() -> None:
    p = _params()
    p.var = torch.full_like(p.var, 1e-6)
    lp = mixture.log_prob(p, torch.full((5, 2), 50.0, dtype=torch.float64))
    assert torch.isfinite(lp).all()  # logsumexp: the direct sum would underflow to log(0)


def _mc_entropy(p: MixtureParams, n: int = 200_000) -> np.ndarray:
    g = torch.Generator().manual_seed(1)
    ests = []
    for i in range(p.mean.shape[0]):
        pi = MixtureParams(p.log_weights[i : i + 1].expand(n, -1), p.mean[i : i + 1].expand(
            n, -1, -1), p.var[i : i + 1].expand(n, -1, -1))  # fmt: skip
        x = mixture.sample(pi, g)
        ests.append(float(-mixture.log_prob(pi, x).mean()))
    return np.array(ests)


def test_entropy_estimate_brackets_the_true_entropy() -> None:
    p = _params(seed=4)
    lower = mixture.entropy(p).numpy()
    upper = mixture.entropy_upper_bound(p).numpy()
    mc = _mc_entropy(p)
    comp = (p.weights * mixture.component_entropy(p)).sum(-1).numpy()
    h_w = -(p.weights * p.log_weights).sum(-1).numpy()
    tol = 0.02  # Monte Carlo standard error at 200 k samples is ~0.003 nats
    assert np.all(comp <= lower + 1e-12)  # tighter than the weighted component entropy
    assert np.all(lower <= mc + tol)
    assert np.all(mc <= upper + tol)
    assert np.all(upper <= comp + h_w + 1e-12)


def test_entropy_is_exact_for_one_gaussian_and_identical_components() -> None:
    var = torch.tensor([[[0.01, 0.04]]], dtype=torch.float64)
    one = MixtureParams(torch.zeros(1, 1, dtype=torch.float64), torch.zeros(1, 1, 2), var)
    exact = 0.5 * math.log((2 * math.pi * math.e) ** 2 * 0.01 * 0.04)
    assert float(mixture.entropy(one)) == pytest.approx(exact)
    same = MixtureParams(
        torch.log(torch.tensor([[0.2, 0.3, 0.5]], dtype=torch.float64)),
        torch.zeros(1, 3, 2, dtype=torch.float64),
        var.expand(1, 3, 2),
    )
    assert float(mixture.entropy(same)) == pytest.approx(exact)


def test_entropy_has_a_gradient() -> None:
    p = _params()
    p.var.requires_grad_(True)
    mixture.entropy(p).sum().backward()
    assert p.var.grad is not None and torch.all(p.var.grad > 0)  # wider is more entropic


def test_sampling_follows_the_weights_and_unclipped_samples_leave_the_box() -> None:
    n = 40_000
    w = torch.tensor([0.7, 0.2, 0.1]).log().expand(n, 3)
    mean = torch.tensor([[-0.9, 0.0], [0.0, 0.0], [0.9, 0.9]]).expand(n, 3, 2)
    var = torch.full((n, 3, 2), 1.0 / 16.0)
    p = MixtureParams(w, mean, var)
    a = mixture.sample(p, torch.Generator().manual_seed(0))
    near_first = float((a[:, 0] < -0.45).float().mean())
    assert 0.6 < near_first < 0.8
    assert float((a.abs() > 1).any(-1).float().mean()) > 0.1  # clipping is the env's job
    # the deterministic action: the mean of the most probable component
    np.testing.assert_allclose(mixture.mode_action(p)[:3].numpy(), [[-0.9, 0.0]] * 3)


def test_networks_have_the_papers_shape_and_bounds() -> None:
    net = MDNActorCritic()
    n_params = sum(p.numel() for p in net.parameters())
    assert n_params == pytest.approx(1.65e6, rel=0.01)
    assert net.actor[0].in_features == 310 and net.actor[-1].out_features == 12
    assert net.mixer is not None and net.mixer[-1].out_features == 3
    assert net.critic[-1].out_features == 1
    obs = torch.randn(64, 310) * 10
    p = net.mixture(obs)
    assert p.mean.shape == (64, 3, 2) and p.var.shape == (64, 3, 2)
    assert torch.all(p.mean.abs() < 1)
    assert torch.all(p.var <= 1 / 16 + 1e-6) and torch.all(p.var > 0)
    torch.testing.assert_close(p.weights.sum(-1), torch.ones(64))
    # initial policy: means ~0, variance sigmoid(0)/16 = 1/32
    torch.testing.assert_close(p.var.mean(), torch.tensor(1 / 32), atol=2e-3, rtol=0)
    single = MDNActorCritic(n_components=1)
    assert single.mixer is None and single.actor[-1].out_features == 4
    assert single.mixture(obs).weights.shape == (64, 1)
