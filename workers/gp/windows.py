"""Overlapping local windows along s: linear cost in track length, seam handled by unwrapping.

The track is cut into W equal cores of about `window_m` (300 m). Each window sees the grouped
nodes of its core plus a data margin on both sides (100 m), in unwrapped coordinates, so a
window across the lap seam of a closed track simply continues past L. Hyperparameters are
global (one kernel for the whole track, as in the paper) and maximise a block-conditional
("Vecchia") approximation of the exact grouped LML:

    log p(y) ≈ Σ_k log p(ȳ_core_k | ȳ_left_k) = Σ_k [LML(left_k ∪ core_k) - LML(left_k)]

where left_k is the `lml_margin_m` just before core k: every node is a target exactly once
and is conditioned on its upstream neighbours, which carry almost all of the information
beyond a few length scales. Predictions come from each window's exact GP on its data
(core + margins) and are blended linearly over `blend_m` around the core boundaries.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import cho_solve, cholesky, solve_triangular

from workers.gp.grouped import GroupedData, LmlBlock, make_blocks, rq_kernel
from workers.gp.progress import Progress


@dataclass(frozen=True)
class WindowLayout:
    """Equal cores covering [0, L) (periodic) or [0, L] (an open stretch)."""

    length_m: float
    periodic: bool
    core_start_m: np.ndarray  # (W,)
    core_end_m: np.ndarray  # (W,)
    margin_m: float  # data each prediction window sees beyond its core
    lml_margin_m: float  # conditioning span of the block likelihood
    blend_m: float  # width of the linear cross-fade between neighbouring windows

    @property
    def n_windows(self) -> int:
        return int(self.core_start_m.size)


def make_layout(
    length_m: float,
    periodic: bool,
    window_m: float,
    margin_m: float,
    lml_margin_m: float,
    blend_m: float,
) -> WindowLayout:
    n_windows = max(1, round(length_m / window_m))
    core = length_m / n_windows
    starts = np.arange(n_windows) * core
    ends = starts + core
    margin = min(margin_m, length_m)
    # The cross-fade must stay inside the data margin and inside one core.
    blend = min(blend_m, core, 2.0 * margin)
    return WindowLayout(
        length_m=length_m,
        periodic=periodic,
        core_start_m=starts,
        core_end_m=ends,
        margin_m=margin,
        lml_margin_m=min(lml_margin_m, margin),
        blend_m=blend,
    )


def in_span(
    x_m: np.ndarray, lo_m: float, hi_m: float, length_m: float, periodic: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Indices of stations whose (unwrapped, for a closed track) copy lies in [lo, hi)."""
    shifts = (-length_m, 0.0, length_m) if periodic else (0.0,)
    idx_parts, xu_parts = [], []
    for shift in shifts:
        xu = x_m + shift
        sel = np.flatnonzero((xu >= lo_m) & (xu < hi_m))
        idx_parts.append(sel)
        xu_parts.append(xu[sel])
    idx = np.concatenate(idx_parts)
    xu = np.concatenate(xu_parts)
    order = np.argsort(xu, kind="stable")
    return idx[order], xu[order]


def lml_blocks(layout: WindowLayout, data: GroupedData) -> list[LmlBlock]:
    """The +LML(left ∪ core) and -LML(left) blocks of the block-conditional likelihood."""
    blocks: list[tuple[np.ndarray, np.ndarray]] = []
    signs: list[float] = []
    length = layout.length_m
    for a, b in zip(layout.core_start_m, layout.core_end_m, strict=True):
        lo = a - layout.lml_margin_m
        if not layout.periodic:
            lo = max(lo, 0.0)
        # An open stretch's last core includes its end node at s = L.
        hi = b if layout.periodic or b < length else b + 1e-9
        blocks.append(in_span(data.x_m, lo, hi, length, layout.periodic))
        signs.append(1.0)
        if lo < a:
            left = in_span(data.x_m, lo, a, length, layout.periodic)
            if left[0].size:
                blocks.append(left)
                signs.append(-1.0)
    return make_blocks(blocks, data, signs)


def blend_weights(layout: WindowLayout, k: int, x_m: np.ndarray) -> np.ndarray:
    """Weight of window k at unwrapped stations x: 1 in the core, linear ramps at its ends."""
    a, b = layout.core_start_m[k], layout.core_end_m[k]
    half = layout.blend_m / 2.0
    if layout.blend_m <= 0.0:
        return ((x_m >= a) & (x_m < b)).astype(np.float64)
    up = np.clip((x_m - (a - half)) / layout.blend_m, 0.0, 1.0)
    down = np.clip(((b + half) - x_m) / layout.blend_m, 0.0, 1.0)
    if not layout.periodic:
        # No neighbour beyond the ends of an open stretch: full weight there.
        if k == 0:
            up = np.ones_like(up)
        if k == layout.n_windows - 1:
            down = np.ones_like(down)
    return up * down


@dataclass
class WindowModel:
    """One window's exact GP on its data: nodes, Cholesky factor of K + σ² diag(h/m), weights."""

    x_m: np.ndarray
    chol: np.ndarray
    alpha: np.ndarray


def fit_window(layout: WindowLayout, data: GroupedData, theta: np.ndarray, k: int) -> WindowModel:
    lo = layout.core_start_m[k] - layout.margin_m
    hi = layout.core_end_m[k] + layout.margin_m
    idx, xu = in_span(data.x_m, lo, hi, layout.length_m, layout.periodic)
    if idx.size == 0:
        # No data near this window (rounds that ended early): the prior holds there.
        return WindowModel(x_m=xu, chol=np.zeros((0, 0)), alpha=np.zeros(0))
    noise = float(np.exp(theta[3]))
    kmat, _ = rq_kernel((xu[:, None] - xu[None, :]) ** 2, theta, with_grad=False)
    kmat[np.diag_indices_from(kmat)] += noise * data.h[idx] / data.count[idx]
    chol = cholesky(kmat, lower=True)
    alpha = cho_solve((chol, True), data.mean[idx])
    return WindowModel(x_m=xu, chol=chol, alpha=alpha)


def predict_window(
    model: WindowModel, theta: np.ndarray, x_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Latent posterior mean and variance (normalised units) at unwrapped stations."""
    c = float(np.exp(theta[0]))
    if model.x_m.size == 0:
        return np.zeros(x_m.size), np.full(x_m.size, c)
    kstar, _ = rq_kernel((x_m[:, None] - model.x_m[None, :]) ** 2, theta, with_grad=False)
    mean = kstar @ model.alpha
    v = solve_triangular(model.chol, kstar.T, lower=True)
    var = np.maximum(c - np.einsum("ij,ij->j", v, v), 0.0)
    return mean, var


def posterior_cov_window(model: WindowModel, theta: np.ndarray, x_m: np.ndarray) -> np.ndarray:
    """Latent posterior covariance (normalised units) at unwrapped stations."""
    prior, _ = rq_kernel((x_m[:, None] - x_m[None, :]) ** 2, theta, with_grad=False)
    if model.x_m.size == 0:
        return prior
    kstar, _ = rq_kernel((x_m[:, None] - model.x_m[None, :]) ** 2, theta, with_grad=False)
    v = solve_triangular(model.chol, kstar.T, lower=True)
    return prior - v.T @ v


def predict_blended(
    layout: WindowLayout,
    data: GroupedData,
    theta: np.ndarray,
    eval_x_m: np.ndarray,
    progress: Progress | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Blended latent mean and variance on stations in [0, L) (or [0, L] for a stretch)."""
    mean = np.zeros(eval_x_m.size)
    var = np.zeros(eval_x_m.size)
    weight = np.zeros(eval_x_m.size)
    half = layout.blend_m / 2.0
    for k in range(layout.n_windows):
        lo = layout.core_start_m[k] - half
        hi = layout.core_end_m[k] + half
        if not layout.periodic:
            lo = -np.inf if k == 0 else lo
            hi = np.inf if k == layout.n_windows - 1 else hi
        idx, xu = in_span(eval_x_m, lo, hi, layout.length_m, layout.periodic)
        if idx.size == 0:
            continue
        model = fit_window(layout, data, theta, k)
        m, v = predict_window(model, theta, xu)
        w = blend_weights(layout, k, xu)
        np.add.at(mean, idx, w * m)
        np.add.at(var, idx, w * v)
        np.add.at(weight, idx, w)
        if progress is not None:
            progress((k + 1) / layout.n_windows, f"window {k + 1}/{layout.n_windows}")
    return mean / weight, var / weight
