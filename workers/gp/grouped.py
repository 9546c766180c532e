"""Exact log marginal likelihood of many rounds, grouped onto a common arc-length grid.

Every point is snapped to the nearest node of a grid of step h (2 m by default, the sample
spacing at 80 km/h and 10 Hz). With m_j points at node j (mean ȳ_j, within-node sum of squares
SS_j, noise variance σ² h_j), the GP log marginal likelihood of all n points factorises
exactly (notes/gp.md):

    log p(y) = log N(ȳ | 0, K + diag(σ² h / m))
               + Σ_j [ -(m_j - 1)/2 · log(2π σ² h_j) - SS_j / (2 σ² h_j) - ½ log m_j ]

so the hyperparameters that maximise the full-data likelihood cost O(G³) in the number of
occupied nodes G instead of O(n³). Snapping moves a point by at most h/2 along s, far below
the kernel's length scale.

The kernel is scikit-learn's `ConstantKernel * RationalQuadratic + WhiteKernel`; it is
evaluated here in closed form (with gradients in log-parameters) so that many small blocks
can be stacked into one batched LAPACK call. `tests/gp` checks it against scikit-learn.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

LOG_2PI = float(np.log(2.0 * np.pi))
N_THETA = 4  # log constant, log length scale (m), log alpha, log noise variance


@dataclass(frozen=True)
class GroupedData:
    """Occupied grid nodes of one variable (normalised units: (y - mean) / std)."""

    x_m: np.ndarray  # node stations
    count: np.ndarray  # m_j >= 1
    mean: np.ndarray  # ȳ_j
    sumsq: np.ndarray  # SS_j, within-node sum of squares around ȳ_j
    h: np.ndarray  # noise shape h_j (ones for the homoscedastic model)

    @property
    def n_points(self) -> int:
        return int(self.count.sum())


def group_onto_grid(
    s_m: np.ndarray, z: np.ndarray, step_m: float, length_m: float, periodic: bool
) -> tuple[GroupedData, float]:
    """Snap points to a grid of about step_m; return the occupied nodes and the exact step."""
    if periodic:
        n_nodes = max(1, round(length_m / step_m))
        step = length_m / n_nodes
        idx = np.rint(s_m / step).astype(np.int64) % n_nodes
    else:
        n_nodes = max(1, round(length_m / step_m)) + 1
        step = length_m / (n_nodes - 1)
        idx = np.clip(np.rint(s_m / step).astype(np.int64), 0, n_nodes - 1)
    count = np.bincount(idx, minlength=n_nodes).astype(np.float64)
    total = np.bincount(idx, weights=z, minlength=n_nodes)
    occupied = count > 0
    mean = np.zeros(n_nodes)
    mean[occupied] = total[occupied] / count[occupied]
    resid = z - mean[idx]
    sumsq = np.bincount(idx, weights=resid * resid, minlength=n_nodes)
    nodes = np.flatnonzero(occupied)
    data = GroupedData(
        x_m=nodes * step,
        count=count[nodes],
        mean=mean[nodes],
        sumsq=sumsq[nodes],
        h=np.ones(nodes.size),
    )
    return data, step


def rq_kernel(
    d2: np.ndarray, theta: np.ndarray, with_grad: bool
) -> tuple[np.ndarray, np.ndarray | None]:
    """C · (1 + d²/(2αℓ²))^(-α) and its gradient in (log C, log ℓ, log α), stacked last."""
    c, ell, alpha = np.exp(theta[:3])
    u = 1.0 + d2 / (2.0 * alpha * ell * ell)
    base = u ** (-alpha)
    k = c * base
    if not with_grad:
        return k, None
    grad = np.empty((*d2.shape, 3))
    grad[..., 0] = k
    grad[..., 1] = c * base / u * d2 / (ell * ell)
    grad[..., 2] = k * (-alpha * np.log(u) + d2 / (2.0 * ell * ell * u))
    return k, grad


def within_node_lml(data: GroupedData, theta: np.ndarray) -> tuple[float, float]:
    """Σ_j of the within-node terms and their derivative in log σ²."""
    noise = float(np.exp(theta[3]))
    var = noise * data.h
    value = float(
        np.sum(
            -0.5 * (data.count - 1.0) * (LOG_2PI + np.log(var))
            - data.sumsq / (2.0 * var)
            - 0.5 * np.log(data.count)
        )
    )
    grad = float(np.sum(-0.5 * (data.count - 1.0) + data.sumsq / (2.0 * var)))
    return value, grad


@dataclass(frozen=True)
class PaddedBlocks:
    """Several node sets stacked to one size; padding rows are decoupled unit rows.

    A padding row has K = 0 off the diagonal, 1 on it, and target 0: it adds log 1 = 0 to the
    log determinant and nothing to the quadratic form or the gradient, so a batch of blocks of
    different sizes goes through one batched Cholesky exactly.
    """

    d2: np.ndarray  # (B, n, n) squared distances between unwrapped node stations
    target: np.ndarray  # (B, n) ȳ at the nodes, 0 on padding
    noise_shape: np.ndarray  # (B, n) h / m at the nodes, 0 on padding
    mask: np.ndarray  # (B, n) 1 for real nodes
    n_real: np.ndarray  # (B,)
    sign: np.ndarray  # (B,) +1 or -1: each block's LML enters the sum with this sign


def pad_blocks(
    blocks: list[tuple[np.ndarray, np.ndarray]], data: GroupedData, signs: list[float]
) -> PaddedBlocks:
    """Stack (node indices, unwrapped stations) pairs into a PaddedBlocks batch."""
    n_max = max(1, max(idx.size for idx, _ in blocks))
    b = len(blocks)
    x = np.zeros((b, n_max))
    target = np.zeros((b, n_max))
    shape = np.zeros((b, n_max))
    mask = np.zeros((b, n_max))
    for i, (idx, xu) in enumerate(blocks):
        k = idx.size
        x[i, :k] = xu
        target[i, :k] = data.mean[idx]
        shape[i, :k] = data.h[idx] / data.count[idx]
        mask[i, :k] = 1.0
    d2 = (x[:, :, None] - x[:, None, :]) ** 2
    return PaddedBlocks(
        d2=d2,
        target=target,
        noise_shape=shape,
        mask=mask,
        n_real=mask.sum(axis=1),
        sign=np.asarray(signs, dtype=np.float64),
    )


def blocks_lml(blocks: PaddedBlocks, theta: np.ndarray) -> tuple[float, np.ndarray]:
    """Σ_b sign_b · log N(ȳ_b | 0, K_b + σ² diag(h/m)) and its gradient in theta (4,)."""
    noise = float(np.exp(theta[3]))
    k, dk = rq_kernel(blocks.d2, theta, with_grad=True)
    assert dk is not None
    pair_mask = blocks.mask[:, :, None] * blocks.mask[:, None, :]
    a = k * pair_mask
    diag = noise * blocks.noise_shape + (1.0 - blocks.mask)
    n = a.shape[-1]
    a[:, np.arange(n), np.arange(n)] += diag
    chol = np.linalg.cholesky(a)
    logdet = 2.0 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)
    eye = np.broadcast_to(np.eye(n), a.shape)
    chol_inv = np.linalg.solve(chol, eye)
    a_inv = np.einsum("bki,bkj->bij", chol_inv, chol_inv)
    alpha = np.einsum("bij,bj->bi", a_inv, blocks.target)
    quad = np.einsum("bi,bi->b", alpha, blocks.target)
    lml = -0.5 * quad - 0.5 * logdet - 0.5 * blocks.n_real * LOG_2PI
    # dLML/dθ = ½ tr((ααᵀ - A⁻¹) dA/dθ); padding rows of dK are masked out.
    w = (alpha[:, :, None] * alpha[:, None, :] - a_inv) * pair_mask
    grad = np.empty((a.shape[0], N_THETA))
    grad[:, :3] = 0.5 * np.einsum("bij,bijk->bk", w, dk)
    grad[:, 3] = 0.5 * noise * np.einsum("bii,bi->b", w, blocks.noise_shape)
    return float(blocks.sign @ lml), blocks.sign @ grad
