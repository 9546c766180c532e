"""Figures: agent vs expert D(s), V(s) bands (the paper's Figs. 6-9) and learning curves."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from workers.rewards.reference import Z_99


def comparison_png(result: Any, band: dict[str, Any], path: str | Path, title: str = "") -> Path:
    """Two panels over the lap: the expert's mean and 99 % band (blue), every agent round
    (red), and the agent's binned mean ± 2.576 σ (orange), as in the paper's figures."""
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
        ax.fill_between(grid, mean - Z_99 * std, mean + Z_99 * std, color="tab:blue",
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
            ax.fill_between(c, m_ - Z_99 * d_, m_ + Z_99 * d_, color="tab:orange", alpha=0.3,
                            label="agent ±2.576 σ (10 m bins)")  # fmt: skip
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


def learning_curve_png(
    points: list[dict[str, Any]],
    path: str | Path,
    title: str = "",
    metrics_rows: list[dict[str, Any]] | None = None,
) -> Path:
    """Training return and episode length per update (from metrics.jsonl) and the periodic
    evaluations (rounds, collisions, fraction inside the expert's band) against minutes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    rows = [r for r in (metrics_rows or []) if r.get("charts/episodic_return") is not None]
    if rows:
        t = np.array([r["time_s"] for r in rows]) / 60.0
        ret = np.array([r["charts/episodic_return"] for r in rows], dtype=float)
        length = np.array([r["charts/episodic_length"] for r in rows], dtype=float)
        k = max(1, len(rows) // 50)  # moving average over ~2 % of the updates
        kernel = np.ones(k) / k
        axes[0].plot(t, ret, color="tab:blue", alpha=0.25, lw=0.8)
        axes[0].plot(t[k - 1 :], np.convolve(ret, kernel, "valid"), color="tab:blue",
                     label="episodic return")  # fmt: skip
        twin = axes[0].twinx()
        twin.plot(t[k - 1 :], np.convolve(length, kernel, "valid"), color="tab:green",
                  label="episode length (steps)")  # fmt: skip
        twin.set_ylabel("episode length (steps)", color="tab:green")
        steps = rows[-1]["global_step"]
    else:
        steps = points[-1]["env_steps"] if points else 0
    axes[0].set_ylabel("episodic return (training)", color="tab:blue")
    mins = [p["minutes"] for p in points]
    axes[1].plot(mins, [p["rounds_completed"] for p in points], "o-", label="rounds completed")
    axes[1].plot(mins, [p["collisions"] for p in points], "s-", label="collisions")
    axes[1].set_title("deterministic evaluation", fontsize=9)
    axes[1].legend()
    axes[2].plot(mins, [p["D_in_band"] for p in points], "o-", label="D in expert band")
    axes[2].plot(mins, [p["V_in_band"] for p in points], "s-", label="V in expert band")
    axes[2].set_ylim(0, 1)
    axes[2].legend()
    for ax in axes:
        ax.set_xlabel("training wall-clock (min)")
        ax.grid(alpha=0.3)
    fig.suptitle(f"{title} ({steps:,} env steps)")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
