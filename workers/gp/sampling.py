"""Sample paths on the 1 m grid, each entirely inside the 99 % band.

Paths are drawn chunk by chunk along the track (one chunk per window core), each chunk from
its window's exact posterior by a Cholesky factor, conditioned on the last `COND_SPAN_M` of
the chunk before it (and, on a closed track, on the start of the first chunk), so the paths
are continuous and cost O(track length). A chunk that leaves the band is redrawn (whole-chunk
rejection given the same past); a path that cannot continue is restarted. Nothing is clipped
or squashed, so the accepted paths are the GP's draws truncated to the band.

Two kinds:
- "predictive" (default): latent posterior + the inflated noise, with the noise correlated
  along s over `noise_corr_m_` (measured from the rounds' residuals), so each path spreads
  like one more round of the driver and the paths fill the band (paper, Figure 5);
- "latent": the latent function's posterior only (hugs the mean; spread shrinks with rounds).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Literal

import numpy as np
from scipy.linalg import solve_triangular

from workers.errors import UserError
from workers.gp.progress import Progress
from workers.gp.windows import WindowModel, fit_window, in_span, posterior_cov_window

if TYPE_CHECKING:
    from workers.gp.estimator import ArcLengthGP

COND_SPAN_M = 40.0  # conditioning span before each chunk: several noise correlation lengths
COND_STRIDE_M = 4.0  # spacing of the conditioning points (the paths are smooth at this scale)
JITTER_REL = 1e-9  # diagonal jitter relative to the mean variance, raised until Cholesky works
MAX_CHUNK_TRIES = 200
MAX_RESTARTS = 50
MAX_NOISE_CORR_M = 300.0


def residual_correlation_length(
    gp: ArcLengthGP, s: np.ndarray, y: np.ndarray, rounds: np.ndarray
) -> float:
    """Lag (m) at which the rounds' residuals from the mean decorrelate to e^(-1/2).

    Residuals of one round are binned on the group grid; the autocorrelation is pooled over
    rounds. For a squared-exponential correlation this lag is its length scale.
    """
    step = float(gp.group_step_m_)
    length = float(gp.track_length_m)
    mu, _ = gp.predict(s)
    resid = y - mu
    n_nodes = max(1, round(length / step)) + (0 if gp.periodic else 1)
    max_lag = min(int(MAX_NOISE_CORR_M / step), n_nodes // 2)
    if max_lag < 1:
        return step
    num = np.zeros(max_lag + 1)
    den = np.zeros(max_lag + 1)
    for r in np.unique(rounds):
        sel = rounds == r
        node = np.rint(s[sel] / step).astype(np.int64) % n_nodes
        total = np.bincount(node, weights=resid[sel], minlength=n_nodes)
        cnt = np.bincount(node, minlength=n_nodes)
        series = np.where(cnt > 0, total / np.maximum(cnt, 1), 0.0)
        valid = (cnt > 0).astype(np.float64)
        for lag in range(max_lag + 1):
            if gp.periodic:
                a, b = series, np.roll(series, -lag)
                va, vb = valid, np.roll(valid, -lag)
            else:
                a, b = series[: n_nodes - lag], series[lag:]
                va, vb = valid[: n_nodes - lag], valid[lag:]
            pair = va * vb
            num[lag] += float(np.sum(a * b * pair))
            den[lag] += float(np.sum(pair))
    cov = num / np.maximum(den, 1.0)
    if cov[0] <= 0:
        return step
    corr = cov / cov[0]
    target = math.exp(-0.5)
    below = np.flatnonzero(corr < target)
    if below.size == 0:
        return float(max_lag * step)
    j = int(below[0])
    # Linear interpolation between the last lag above and the first below the target.
    frac = (corr[j - 1] - target) / max(corr[j - 1] - corr[j], 1e-12)
    return float(max(step, (j - 1 + frac) * step))


def _chunks(gp: ArcLengthGP) -> list[tuple[int, float, float]]:
    """(window, start, end) of each chunk; a single window is split so the seam is joined."""
    layout = gp.layout()
    if layout.n_windows == 1 and layout.periodic:
        half = layout.length_m / 2.0
        return [(0, 0.0, half), (0, half, layout.length_m)]
    return [
        (k, float(a), float(b))
        for k, (a, b) in enumerate(zip(layout.core_start_m, layout.core_end_m, strict=True))
    ]


def _robust_cholesky(cov: np.ndarray) -> np.ndarray:
    scale = float(np.mean(np.diag(cov))) or 1.0
    jitter = JITTER_REL * scale
    eye = np.eye(cov.shape[0])
    for _ in range(12):
        try:
            return np.linalg.cholesky(cov + jitter * eye)
        except np.linalg.LinAlgError:
            jitter *= 10.0
    raise np.linalg.LinAlgError("posterior covariance is not positive definite")


def draw_bounded_paths(
    gp: ArcLengthGP,
    n: int = 100,
    seed: int = 0,
    kind: Literal["predictive", "latent"] = "predictive",
    progress: Progress | None = None,
) -> np.ndarray:
    """(n, G) paths in the variable's units, every value inside mean_ ± band_z·std_."""
    if n < 1:
        raise UserError(f"n={n}: ask for at least one sample path")
    if kind not in ("predictive", "latent"):
        raise UserError(f"kind={kind!r}: choose 'predictive' or 'latent'")
    layout = gp.layout()
    grid = gp.grid_s_m_
    length = layout.length_m
    data = gp.grouped_data()
    theta = gp.theta_
    y_std = float(gp.y_std_)
    bound = float(gp.band_z) * gp.std_
    noise_var_norm = float(np.exp(theta[3])) * gp.noise_inflation_
    ell_noise = float(gp.noise_corr_m_)
    rng = np.random.default_rng(seed)

    # Per chunk: its grid indices, the conditioning indices and the joint Cholesky factor.
    plan = []
    chunks = _chunks(gp)
    models: dict[int, WindowModel] = {}
    for c, (k, a, b) in enumerate(chunks):
        hi = b if (layout.periodic or c < len(chunks) - 1) else b + 1e-9
        new_idx, new_x = in_span(grid, a, hi, length, layout.periodic)
        cond_idx_parts, cond_x_parts = [], []
        if c > 0:
            pa, pb = chunks[c - 1][1], chunks[c - 1][2]
            lo = max(pa, a - COND_SPAN_M)
            sel = np.flatnonzero((grid >= lo) & (grid < pb))[::-1][:: max(1, round(COND_STRIDE_M))]
            cond_idx_parts.append(sel)
            cond_x_parts.append(grid[sel])
            if layout.periodic and c == len(chunks) - 1:
                fa, fb = chunks[0][1], chunks[0][2]
                sel0 = np.flatnonzero((grid >= fa) & (grid < min(fb, fa + COND_SPAN_M)))
                sel0 = sel0[:: max(1, round(COND_STRIDE_M))]
                cond_idx_parts.append(sel0)
                cond_x_parts.append(grid[sel0] + length)
        cond_idx = np.concatenate(cond_idx_parts) if cond_idx_parts else np.zeros(0, np.int64)
        cond_x = np.concatenate(cond_x_parts) if cond_x_parts else np.zeros(0)
        if k not in models:
            models[k] = fit_window(layout, data, theta, k)
        x_all = np.concatenate([cond_x, new_x])
        cov = posterior_cov_window(models[k], theta, x_all)
        if kind == "predictive":
            h = gp._interp(
                grid, gp.noise_shape_, np.mod(x_all, length) if layout.periodic else x_all
            )
            corr = np.exp(-0.5 * ((x_all[:, None] - x_all[None, :]) / ell_noise) ** 2)
            cov = cov + noise_var_norm * np.sqrt(h[:, None] * h[None, :]) * corr
        chol = _robust_cholesky(cov * y_std * y_std)
        nc = cond_idx.size
        plan.append((new_idx, cond_idx, chol[:nc, :nc], chol[nc:, :nc], chol[nc:, nc:]))

    out = np.zeros((n, grid.size))
    done = np.zeros(n, dtype=bool)
    for _restart in range(MAX_RESTARTS):
        todo = np.flatnonzero(~done)
        dev = np.zeros((todo.size, grid.size))
        alive = np.ones(todo.size, dtype=bool)
        for c, (new_idx, cond_idx, l_cc, l_nc, l_nn) in enumerate(plan):
            rows = np.flatnonzero(alive)
            if rows.size == 0:
                break
            shift = np.zeros((rows.size, new_idx.size))
            if cond_idx.size:
                eps_c = solve_triangular(l_cc, dev[np.ix_(rows, cond_idx)].T, lower=True)
                shift = (l_nc @ eps_c).T
            pending = np.arange(rows.size)
            for _try in range(MAX_CHUNK_TRIES):
                draw = shift[pending] + rng.standard_normal((pending.size, new_idx.size)) @ l_nn.T
                ok = np.all(np.abs(draw) <= bound[new_idx], axis=1)
                dev[np.ix_(rows[pending[ok]], new_idx)] = draw[ok]
                pending = pending[~ok]
                if pending.size == 0:
                    break
            alive[rows[pending]] = False
            if progress is not None:
                progress((c + 1) / len(plan), f"chunk {c + 1}/{len(plan)}")
        out[todo[alive]] = dev[alive]
        done[todo[alive]] = True
        if done.all():
            break
    else:
        raise RuntimeError(
            f"could not draw {n} paths inside the band after {MAX_RESTARTS} restarts; "
            "use kind='latent' or refit with more rounds"
        )
    return gp.mean_[None, :] + out
