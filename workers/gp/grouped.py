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
are cheap to evaluate in a loop. `tests/gp` checks it against scikit-learn.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dpotrf, dpotri, dpotrs
from scipy.ndimage import gaussian_filter1d

LOG_2PI = float(np.log(2.0 * np.pi))
N_THETA = 4  # log constant, log length scale (m), log alpha, log noise variance
SLOPE_SMOOTH_M = 4.0  # smoothing of the pilot slope: a few samples, far below length scales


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


def _node_stats(
    idx: np.ndarray, z: np.ndarray, n_nodes: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    count = np.bincount(idx, minlength=n_nodes).astype(np.float64)
    total = np.bincount(idx, weights=z, minlength=n_nodes)
    mean = np.zeros(n_nodes)
    occupied = count > 0
    mean[occupied] = total[occupied] / count[occupied]
    resid = z - mean[idx]
    sumsq = np.bincount(idx, weights=resid * resid, minlength=n_nodes)
    return count, mean, sumsq


def _pilot_slope(count: np.ndarray, mean: np.ndarray, step: float, periodic: bool) -> np.ndarray:
    """d(mean)/ds at the nodes from the node means, smoothed over SLOPE_SMOOTH_M."""
    n = mean.size
    occupied = count > 0
    if occupied.sum() < 3:
        return np.zeros(n)
    x = np.arange(n, dtype=np.float64)
    filled = np.interp(x, x[occupied], mean[occupied], period=n if periodic else None)
    mode = "wrap" if periodic else "nearest"
    smooth = gaussian_filter1d(filled, SLOPE_SMOOTH_M / step, mode=mode)
    if periodic:
        return (np.roll(smooth, -1) - np.roll(smooth, 1)) / (2.0 * step)
    return np.gradient(smooth, step)


def group_onto_grid(
    s_m: np.ndarray,
    z: np.ndarray,
    step_m: float,
    length_m: float,
    periodic: bool,
    slope_correct: bool = True,
) -> tuple[GroupedData, float]:
    """Snap points to a grid of about step_m; return the occupied nodes and the exact step.

    With `slope_correct`, each value is first moved along the local slope of the data's
    mean to its node (y - slope · (s - x_node)): snapping then no longer biases steep
    stretches such as lane changes (0.15 m of D per m of s), and the result hardly depends
    on where the grid's nodes fall (a half-step shift moved the mean by 0.09 m without it).
    """
    if periodic:
        n_nodes = max(1, round(length_m / step_m))
        step = length_m / n_nodes
        idx = np.rint(s_m / step).astype(np.int64) % n_nodes
        offset = s_m - np.rint(s_m / step) * step
    else:
        n_nodes = max(1, round(length_m / step_m)) + 1
        step = length_m / (n_nodes - 1)
        idx = np.clip(np.rint(s_m / step).astype(np.int64), 0, n_nodes - 1)
        offset = s_m - idx * step
    count, mean, sumsq = _node_stats(idx, z, n_nodes)
    if slope_correct:
        slope = _pilot_slope(count, mean, step, periodic)
        z = z - slope[idx] * offset
        count, mean, sumsq = _node_stats(idx, z, n_nodes)
    nodes = np.flatnonzero(count > 0)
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
    r = d2 / (2.0 * alpha * ell * ell)
    log_u = np.log1p(r)  # one log serves the kernel and both gradients
    k = c * np.exp(-alpha * log_u)
    if not with_grad:
        return k, None
    q = r / (1.0 + r)
    grad = np.empty((*d2.shape, 3))
    grad[..., 0] = k
    grad[..., 1] = 2.0 * alpha * k * q  # d k / d log ℓ
    grad[..., 2] = alpha * k * (q - log_u)  # d k / d log α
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
class LmlBlock:
    """One node set of the block likelihood: its squared distances, targets and noise shape."""

    d2: np.ndarray  # (n, n) squared distances between unwrapped node stations
    target: np.ndarray  # (n,) ȳ at the nodes
    noise_shape: np.ndarray  # (n,) h / m at the nodes
    sign: float  # +1 or -1: the block's LML enters the sum with this sign


def make_blocks(
    blocks: list[tuple[np.ndarray, np.ndarray]], data: GroupedData, signs: list[float]
) -> list[LmlBlock]:
    """(node indices, unwrapped stations) pairs → LmlBlocks (distances computed once)."""
    out = []
    for (idx, xu), sign in zip(blocks, signs, strict=True):
        if idx.size == 0:
            continue
        out.append(
            LmlBlock(
                d2=(xu[:, None] - xu[None, :]) ** 2,
                target=data.mean[idx],
                noise_shape=data.h[idx] / data.count[idx],
                sign=float(sign),
            )
        )
    return out


def block_lml(block: LmlBlock, theta: np.ndarray) -> tuple[float, np.ndarray]:
    """log N(ȳ | 0, K + σ² diag(h/m)) of one block and its gradient in theta (4,)."""
    noise = float(np.exp(theta[3]))
    k, dk = rq_kernel(block.d2, theta, with_grad=True)
    assert dk is not None
    n = k.shape[0]
    a = k.copy()
    a[np.diag_indices(n)] += noise * block.noise_shape
    chol, info = dpotrf(a, lower=1, clean=1, overwrite_a=1)
    if info != 0:
        raise np.linalg.LinAlgError("kernel matrix is not positive definite")
    logdet = 2.0 * float(np.log(np.diag(chol)).sum())
    alpha, _ = dpotrs(chol, block.target, lower=1)
    a_inv, info = dpotri(chol, lower=1)
    if info != 0:
        raise np.linalg.LinAlgError("kernel matrix inverse failed")
    # dpotri fills one triangle only.
    a_inv = np.tril(a_inv) + np.tril(a_inv, -1).T
    lml = -0.5 * float(alpha @ block.target) - 0.5 * logdet - 0.5 * n * LOG_2PI
    # dLML/dθ = ½ tr((ααᵀ - A⁻¹) dA/dθ)
    w = np.outer(alpha, alpha) - a_inv
    grad = np.empty(N_THETA)
    grad[:3] = 0.5 * np.tensordot(w, dk, axes=([0, 1], [0, 1]))
    grad[3] = 0.5 * noise * float(np.diag(w) @ block.noise_shape)
    return lml, grad


def blocks_lml(blocks: list[LmlBlock], theta: np.ndarray) -> tuple[float, np.ndarray]:
    """Σ_b sign_b · LML_b and its gradient (many small LAPACK calls, one thread each)."""
    total = 0.0
    grad = np.zeros(N_THETA)
    for block in blocks:
        value, g = block_lml(block, theta)
        total += block.sign * value
        grad += block.sign * g
    return total, grad
