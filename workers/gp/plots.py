"""The paper's Figure 4 (rounds, GP mean, shaded 99 % band) and Figure 5 (sample paths) as PNGs.

Each figure has a row for D(s) and one for V(s): the whole lap on the left and, as the
paper's insets do, a zoom on the right (by default 400 m around the widest D band, a lane
change).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from workers.gp.driver import UNITS, DriverGP
from workers.gp.estimator import ArcLengthGP

ROUND_COLOR = "tab:red"
GP_COLOR = "tab:blue"
ZOOM_WIDTH_M = 400.0
LABELS = {"D": "track position D", "V": "speed V"}


def default_zoom(fit: DriverGP) -> tuple[float, float]:
    """400 m around the station where the D band is widest (usually a lane change)."""
    gp = fit.D_
    s_star = float(gp.grid_s_m_[int(np.argmax(gp.std_))])
    lo = min(max(0.0, s_star - ZOOM_WIDTH_M / 2), max(0.0, gp.track_length_m - ZOOM_WIDTH_M))
    return lo, min(float(gp.track_length_m), lo + ZOOM_WIDTH_M)


def _rounds(ax: plt.Axes, gp: ArcLengthGP, lo: float, hi: float) -> None:
    s, y, r = gp.points_s_m_, gp.points_y_, gp.points_round_
    for i, rid in enumerate(np.unique(r)):
        sel = (r == rid) & (s >= lo) & (s <= hi)
        order = np.argsort(s[sel])
        ax.plot(
            s[sel][order],
            y[sel][order],
            color=ROUND_COLOR,
            lw=0.5,
            alpha=0.6,
            label="rounds" if i == 0 else None,
        )


def _band(ax: plt.Axes, gp: ArcLengthGP, lo: float, hi: float) -> None:
    g = gp.grid_s_m_
    sel = (g >= lo) & (g <= hi)
    low, high = gp.band()
    ax.fill_between(
        g[sel], low[sel], high[sel], color=GP_COLOR, alpha=0.25, lw=0, label="99 % band"
    )
    ax.plot(g[sel], gp.mean_[sel], color=GP_COLOR, lw=1.2, label="GP mean")


def _axes_grid(title: str) -> tuple[plt.Figure, np.ndarray]:
    fig, axes = plt.subplots(
        2, 2, figsize=(15, 7), gridspec_kw={"width_ratios": [3, 1]}, constrained_layout=True
    )
    fig.suptitle(title)
    return fig, axes


def _label(ax: plt.Axes, name: str) -> None:
    ax.set_xlabel("arc length s (m)")
    ax.set_ylabel(f"{LABELS.get(name, name)} ({UNITS.get(name, '')})")
    ax.grid(alpha=0.3)


def figure4(
    fit: DriverGP, path: str | Path, zoom_m: tuple[float, float] | None = None, title: str = ""
) -> Path:
    """Rounds (red), GP mean (blue) and the 99 % band of D(s) and V(s)."""
    lo, hi = zoom_m or default_zoom(fit)
    fig, axes = _axes_grid(title or f"GP fit of {fit.driver_ or 'driver'}: rounds and 99 % band")
    for row, (name, gp) in enumerate(fit.fits().items()):
        for col, (a, b) in enumerate(((0.0, float(gp.track_length_m)), (lo, hi))):
            ax = axes[row, col]
            _rounds(ax, gp, a, b)
            _band(ax, gp, a, b)
            ax.set_xlim(a, b)
            _label(ax, name)
        axes[row, 0].legend(loc="lower right", fontsize=8)
        axes[row, 0].set_title(
            f"{name}(s): {gp.n_rounds_} rounds, coverage {100 * gp.coverage_:.2f} %", fontsize=10
        )
        axes[row, 1].set_title(f"zoom {lo:.0f}-{hi:.0f} m", fontsize=10)
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def figure5(
    fit: DriverGP,
    path: str | Path,
    n: int = 100,
    seed: int = 0,
    zoom_m: tuple[float, float] | None = None,
    title: str = "",
) -> Path:
    """n sample paths (dashed) of D(s) and V(s), each inside the 99 % band, and the means."""
    lo, hi = zoom_m or default_zoom(fit)
    paths = dict(zip(("D", "V"), fit.sample_paths(n, seed), strict=True))
    fig, axes = _axes_grid(title or f"{n} sample paths inside the 99 % band (seed {seed})")
    for row, (name, gp) in enumerate(fit.fits().items()):
        g = gp.grid_s_m_
        low, high = gp.band()
        for col, (a, b) in enumerate(((0.0, float(gp.track_length_m)), (lo, hi))):
            ax = axes[row, col]
            sel = (g >= a) & (g <= b)
            ax.plot(g[sel], paths[name][:, sel].T, ls="--", lw=0.4, alpha=0.35, color="0.35")
            ax.plot(g[sel], low[sel], color=GP_COLOR, lw=0.6, ls=":")
            ax.plot(g[sel], high[sel], color=GP_COLOR, lw=0.6, ls=":")
            ax.plot(g[sel], gp.mean_[sel], color=GP_COLOR, lw=1.4)
            ax.set_xlim(a, b)
            _label(ax, name)
        axes[row, 0].set_title(f"{name}(s): samples (dashed), mean (solid), band (dotted)")
        axes[row, 1].set_title(f"zoom {lo:.0f}-{hi:.0f} m", fontsize=10)
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
