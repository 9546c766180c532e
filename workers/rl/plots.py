"""Figures of a training: the learning curve. (Agent vs expert bands: workers.pipeline.plots.)"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


def learning_curve_png(
    points: list[dict[str, Any]],
    path: str | Path,
    title: str = "",
    metrics_rows: list[dict[str, Any]] | None = None,
    marks: dict[str, float] | None = None,
) -> Path:
    """Training return and episode length per update (from metrics.jsonl) and the periodic
    evaluations (rounds, collisions, fraction inside the expert's band) against minutes;
    `marks` draws a labelled vertical line at each given minute (e.g. a stage switch)."""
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
        for label, minute in (marks or {}).items():
            ax.axvline(minute, color="0.4", ls="--", lw=1)
            ax.annotate(label, (minute, 1.0), xycoords=("data", "axes fraction"), fontsize=8,
                        rotation=90, va="top", ha="right", color="0.3")  # fmt: skip
    fig.suptitle(f"{title} ({steps:,} env steps)")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
