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


def learning_curve_png(points: list[dict[str, Any]], path: str | Path, title: str = "") -> Path:
    """Evaluation points (minutes, env_steps, D_in_band, V_in_band, rounds, collisions)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mins = [p["minutes"] for p in points]
    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    axes[0].plot(mins, [p.get("train_return") for p in points], "o-")
    axes[0].set_ylabel("mean episodic return (training)")
    axes[1].plot(mins, [p["rounds_completed"] for p in points], "o-", label="rounds completed")
    axes[1].plot(mins, [p["collisions"] for p in points], "s-", label="collisions")
    axes[1].legend()
    axes[2].plot(mins, [p["D_in_band"] for p in points], "o-", label="D in band")
    axes[2].plot(mins, [p["V_in_band"] for p in points], "s-", label="V in band")
    axes[2].set_ylim(0, 1)
    axes[2].legend()
    for ax in axes:
        ax.set_xlabel("training wall-clock (min)")
        ax.grid(alpha=0.3)
    steps = points[-1]["env_steps"] if points else 0
    fig.suptitle(f"{title} ({steps:,} env steps)")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
