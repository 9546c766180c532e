"""Figures of an evaluation: agent vs expert D(s), V(s) bands (the paper's Figs. 6-9)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from workers.gp.estimator import BAND_Z_99


def comparison_png(result: Any, band: dict[str, Any], path: str | Path, title: str = "") -> Path:
    """Two panels over the lap: the expert's mean and 99 % band (blue), every agent round
    (red), and the agent's binned mean ± BAND_Z_99 σ (orange), as in the paper's figures."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    step = float(band["grid_step_m"])
    grid = np.arange(len(band["D_mean"])) * step
    s = result.trace["station_in_lap"]
    fig, axes = plt.subplots(2, 1, figsize=(12, 7), sharex=True)
    for ax, key, unit in ((axes[0], "D", "m"), (axes[1], "V", "km/h")):
        mean = np.asarray(band[f"{key}_mean"])
        std = np.asarray(band[f"{key}_std"])
        lo, hi = mean - BAND_Z_99 * std, mean + BAND_Z_99 * std
        ax.fill_between(grid, lo, hi, color="tab:blue",
                        alpha=0.25, label="expert 99 % band")  # fmt: skip
        ax.plot(grid, mean, color="tab:blue", lw=1.0, label="expert mean")
        y = result.trace[key]
        # One line per round: break the line where the station wraps to a new lap.
        breaks = np.flatnonzero(np.diff(s) < 0) + 1
        for j, (ss, yy) in enumerate(zip(np.split(s, breaks), np.split(y, breaks), strict=True)):
            ax.plot(ss, yy, color="tab:red", lw=0.5, alpha=0.7, label="agent" if j == 0 else None)
        bins = np.arange(0.0, grid[-1] + 10.0, 10.0)  # 10 m bins for the agent's band
        idx = np.digitize(s, bins)
        centers, mu, sd = [], [], []
        for b in np.unique(idx):
            sel = idx == b
            if sel.sum() >= 2:
                centers.append(float(np.mean(s[sel])))
                mu.append(float(np.mean(y[sel])))
                sd.append(float(np.std(y[sel])))
        if centers:
            c, m_, d_ = np.array(centers), np.array(mu), np.array(sd)
            ax.fill_between(c, m_ - BAND_Z_99 * d_, m_ + BAND_Z_99 * d_, color="tab:orange",
                            alpha=0.3, label=f"agent ±{BAND_Z_99} σ (10 m bins)")  # fmt: skip
            ax.plot(c, m_, color="tab:orange", lw=1.0)
        ax.set_ylabel(f"{key} ({unit})")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8, ncol=4)
    axes[1].set_xlabel("station in lap s (m)")
    fig.suptitle(
        f"{title}  rounds {result.rounds_completed}, collisions {result.collisions}, "
        f"D in band {result.D_in_band:.0%}, V in band {result.V_in_band:.0%}, "
        f"speed bias {result.speed_bias_kmh:+.1f} km/h"
    )
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


CURVATURE_BIN_EDGES_1PM = (0.0, 0.001, 0.003, 0.005, 0.007, 0.009, 0.012)  # |κ| bins (1/m)


def _reasons(attempts: list[dict[str, Any]]) -> str:
    return "/".join(sorted({str(a["reason"]).replace("_", " ") for a in attempts}))


def barricades_curvature_png(
    rows: list[dict[str, Any]],
    path: str | Path,
    title: str = "",
    attempts: list[dict[str, Any]] | None = None,
) -> Path:
    """Collisions against the road's local curvature: top, every barricade met, passed
    (green) or hit (red), at its |κ| and the agent's speed there, and each attempt that
    left the road (black x; `attempts`: the attempt rows of
    `workers.pipeline.barricades.outcomes`) at the |κ| and speed where it did; bottom, the
    share hit per curvature bin with the encounters counted."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from workers.pipeline.barricades import by_curvature

    k = np.array([r["curvature_1pm"] for r in rows], dtype=np.float64)
    v = np.array([r["speed_kmh"] for r in rows], dtype=np.float64)
    hit = np.array([r["hit"] for r in rows], dtype=bool)
    passed = np.array([r["passed"] for r in rows], dtype=bool)
    other = ~hit & ~passed
    fig, axes = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    ax = axes[0]
    for sel, colour, label in ((passed, "tab:green", "passed"), (hit, "tab:red", "hit"),
                               (other, "tab:gray", "reached, ended otherwise")):  # fmt: skip
        if sel.any():
            ax.scatter(k[sel], v[sel], s=18, c=colour, alpha=0.6, label=f"{label} ({sel.sum()})")
    left = [a for a in attempts or [] if a["reason"] not in ("rounds_completed", "collision")]
    if left:
        label = f"attempt ended {_reasons(left)} ({len(left)})"
        ax.scatter([a["curvature_1pm"] for a in left], [a["speed_kmh"] for a in left], s=40,
                   c="black", marker="x", label=label)  # fmt: skip
    ax.set_ylabel("agent speed there (km/h)")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    k_left = max((float(a["curvature_1pm"]) for a in left), default=0.0)
    top = max(CURVATURE_BIN_EDGES_1PM[-1], float(k.max(initial=0.0)) * 1.05, k_left * 1.05)
    edges = [e for e in CURVATURE_BIN_EDGES_1PM if e < top] + [top]
    bins = by_curvature(rows, edges)
    ax = axes[1]
    centers = [(b["lo_1pm"] + b["hi_1pm"]) / 2 for b in bins]
    widths = [(b["hi_1pm"] - b["lo_1pm"]) * 0.9 for b in bins]
    rates = [0.0 if b["encounters"] == 0 else b["hit_rate"] for b in bins]
    ax.bar(centers, rates, width=widths, color="tab:red", alpha=0.7)
    for c, b, r in zip(centers, bins, rates, strict=True):
        ax.text(c, r + 0.02, f"{b['hits']}/{b['encounters']}", ha="center", fontsize=8)
    ax.set_ylim(0, 1.1)
    ax.set_ylabel("share hit")
    ax.set_xlabel("local curvature |κ| (1/m), max over 50 m before to 10 m after")
    ax.grid(alpha=0.3)
    ended = f"; {len(left)} attempts ended {_reasons(left)}" if left else ""
    fig.suptitle(
        f"{title}\nbarricades: {passed.sum()} passed, {hit.sum()} hit of {len(rows)} met{ended}",
        fontsize=10,
    )
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
