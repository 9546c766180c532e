"""Pictures of drives: D(s) and V(s) of every round, like the paper's Figure 4."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from workers.human.drive import Drive
from workers.sim import get_layout, get_track


def plot_rounds(drives: Sequence[Drive], path: str | Path, title: str | None = None) -> Path:
    """Track position and speed over the station within the lap, one line per round.

    Barricades are marked on the D panel at their station and lane. Practice rounds are
    drawn dashed and grey when present.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not drives:
        raise ValueError("no drives to plot: pass at least one round")
    track = get_track(drives[0].track)
    layout = get_layout(drives[0].layout, track, drives[0].layout_seed)
    fig, (ax_d, ax_v) = plt.subplots(2, 1, figsize=(12, 6.5), dpi=110, sharex=True)
    for d in drives:
        s = d.station_in_lap(track.length_m)
        style = {"color": "0.6", "ls": "--", "lw": 0.6} if d.practice else {"lw": 0.7}
        label = f"{d.driver} r{d.round}" + (" (practice)" if d.practice else "")
        ax_d.plot(s, d["D_m"], label=label, **style)
        ax_v.plot(s, d["V_kmh"], **style)
    for o in layout.obstacles:
        ax_d.plot([o.station_m], [o.track_position_m], "s", color="k", ms=4)
    ax_d.axhline(0.0, color="k", lw=0.5)
    for edge in (-6, 6):
        ax_d.axhline(edge, color="k", lw=1.0)
    ax_d.set_ylim(-6.5, 6.5)
    ax_d.set_ylabel("track position D (m, right +)")
    ax_v.set_ylabel("speed V (km/h)")
    ax_v.set_xlabel("station s (m)")
    drivers = sorted({d.driver for d in drives})
    sources = sorted({d.source for d in drives})
    ax_d.set_title(
        title or f"{', '.join(drivers)} on {track.name} / {layout.name} ({', '.join(sources)})"
    )
    if len(drives) <= 12:
        ax_d.legend(fontsize=6, ncol=6, loc="lower left")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
