"""Top-down pictures of a track and layout, optionally with drives on it (matplotlib)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from workers.sim.layouts import get_layout
from workers.sim.track import HALF_ROAD_M
from workers.sim.tracks import get_track


def render_png(
    path: str | Path,
    track: str = "paper",
    layout: str = "paper17",
    layout_seed: int | None = None,
    drives: Sequence[tuple[str, np.ndarray, np.ndarray]] = (),
    title: str | None = None,
) -> Path:
    """Draw the road, lane divider and barricades; `drives` are (label, x, y) polylines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon

    t = get_track(track)
    lay = get_layout(layout, t, layout_seed)
    right, left = t.sample(1.0, HALF_ROAD_M)[:, :2], t.sample(1.0, -HALF_ROAD_M)[:, :2]
    center = t.sample(1.0, 0.0)[:, :2]
    fig, ax = plt.subplots(figsize=(9, 9), dpi=110)
    road = np.vstack([right, right[:1], left[:1], left[::-1]])
    ax.fill(road[:, 0], road[:, 1], color="0.82", lw=0)
    for edge in (right, left):
        closed = np.vstack([edge, edge[:1]])
        ax.plot(closed[:, 0], closed[:, 1], color="0.25", lw=0.8)
    ax.plot(center[:, 0], center[:, 1], color="white", lw=0.6, ls=(0, (4, 4)))
    for o, poly in zip(lay.obstacles, lay.polygons, strict=True):
        color = "tab:red" if o.lane == "right" else "tab:orange"
        ax.add_patch(Polygon(poly, closed=True, color=color, zorder=3))
        ax.plot(*poly.mean(axis=0), marker="o", ms=4, color=color, zorder=3)
    for label, x, y in drives:
        ax.plot(x, y, lw=1.0, label=label, zorder=4)
    x0, y0, _h0 = t.pose(0.0)
    ax.annotate("start", (x0, y0), xytext=(x0 - 40, y0 - 80), arrowprops={"arrowstyle": "->"})
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    n_r, n_l = lay.count("right"), lay.count("left")
    ax.set_title(
        title
        or f"{t.name}: {t.length_m / 1000:.2f} km, layout {lay.name} "
        f"({len(lay)} barricades: {n_r} right, {n_l} left)"
    )
    if drives:
        ax.legend(loc="best", fontsize=8)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
    return path
