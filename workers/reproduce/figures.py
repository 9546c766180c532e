"""The report's figures: our reproductions of the paper's Figs 7-11 and the study's own.

The paper's figures are not available as images; the report describes each beside ours.
Every function takes a `StudyResults`, writes one PNG and returns its name, or None when
the data it needs is not there (the report then says why).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from workers.gp.estimator import BAND_Z_99
from workers.reproduce.results import EvalOutcome, StudyResults

BIN_M = 10.0  # the agent's binned band when it has no GP fit (fewer than 2 rounds)
PAPER_KEYS = ("fig7", "fig8", "fig9", "fig10", "fig11", "generalization", "curvature", "ablations")
EXPERT_COLOR, AGENT_COLOR, ROUND_COLOR = "tab:blue", "tab:orange", "tab:red"


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, folder: Path, name: str) -> str:
    folder.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(folder / name, dpi=100)
    _plt().close(fig)
    return name


def first_eval(r: StudyResults, group: str, mode: str) -> EvalOutcome | None:
    found = [e for e in r.evals(group=group, mode=mode, stage="evaluate") if e.trace is not None]
    return min(found, key=lambda e: e.training) if found else None


def agent_band(e: EvalOutcome) -> tuple[dict[str, np.ndarray], str]:
    """The agent's GP band, else a binned mean ± z σ of its points (said in the legend)."""
    if e.agent_band is not None:
        return e.agent_band, f"agent GP mean ± {BAND_Z_99} σ"
    assert e.trace is not None
    s, out = e.trace["station_in_lap"], {}
    edges = np.arange(0.0, float(np.max(s, initial=0.0)) + BIN_M, BIN_M)
    idx = np.digitize(s, edges)
    keep = [b for b in np.unique(idx) if np.sum(idx == b) >= 2]
    out["s_m"] = np.array([np.mean(s[idx == b]) for b in keep])
    for key in ("D", "V"):
        y = e.trace[key]
        out[f"{key}_mean"] = np.array([np.mean(y[idx == b]) for b in keep])
        out[f"{key}_std"] = np.array([np.std(y[idx == b]) for b in keep])
    return out, f"agent binned mean ± {BAND_Z_99} σ ({BIN_M:.0f} m bins; too few rounds for a GP)"


def _band(ax: Any, b: dict[str, np.ndarray], key: str, color: str, label: str) -> None:
    if len(b["s_m"]) == 0:
        return
    mean, std = np.asarray(b[f"{key}_mean"]), np.asarray(b[f"{key}_std"])
    ax.fill_between(
        b["s_m"],
        mean - BAND_Z_99 * std,
        mean + BAND_Z_99 * std,
        color=color,
        alpha=0.25,
        label=label,
    )
    ax.plot(b["s_m"], mean, color=color, lw=1.0)


def _rounds(ax: Any, e: EvalOutcome, key: str) -> None:
    assert e.trace is not None
    s, y, rid = e.trace["station_in_lap"], e.trace[key], e.trace["round"]
    for j, r in enumerate(np.unique(rid)):
        m = rid == r
        ax.plot(
            s[m],
            y[m],
            color=ROUND_COLOR,
            lw=0.5,
            alpha=0.7,
            label=f"agent rounds ({np.unique(rid).size})" if j == 0 else None,
        )


def _title(e: EvalOutcome, what: str) -> str:
    s = e.summary
    return (
        f"{what} — {e.training}, {e.mode} driving: rounds {s.get('rounds_completed')}, "
        f"collisions {s.get('collisions')}, "
        f"speed bias {s.get('speed_bias_kmh', float('nan')):+.1f} km/h"
        " (synthetic expert)"
    )


def agent_figure(
    r: StudyResults, group: str, mode: str, folder: Path, name: str, fig_label: str
) -> str | None:
    """Figs 7 and 9: the agent's rounds (red) and its GP mean and 99 % band (orange)."""
    e = first_eval(r, group, mode)
    if e is None:
        return None
    plt = _plt()
    band, label = agent_band(e)
    fig, axes = plt.subplots(2, 1, figsize=(11, 6.5), sharex=True)
    for ax, key, unit in ((axes[0], "D", "m"), (axes[1], "V", "km/h")):
        _rounds(ax, e, key)
        _band(ax, band, key, AGENT_COLOR, label)
        ax.set_ylabel(f"{'track position' if key == 'D' else 'speed'} {key} ({unit})")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[1].set_xlabel("station in lap s (m)")
    fig.suptitle(_title(e, fig_label), fontsize=10)
    return _save(fig, folder, name)


def comparison_figure(
    r: StudyResults, group: str, mode: str, folder: Path, name: str, fig_label: str
) -> str | None:
    """Figs 8 and 10: the agent's and the expert's GP means and 99 % bands."""
    e = first_eval(r, group, mode)
    human = e.band if e is not None and e.band is not None else r.human_band
    if e is None or human is None:
        return None
    plt = _plt()
    band, label = agent_band(e)
    fig, axes = plt.subplots(2, 1, figsize=(11, 6.5), sharex=True)
    for ax, key, unit in ((axes[0], "D", "m"), (axes[1], "V", "km/h")):
        _band(ax, human, key, EXPERT_COLOR, f"expert GP mean ± {BAND_Z_99} σ (synthetic)")
        _band(ax, band, key, AGENT_COLOR, label)
        ax.set_ylabel(f"{key} ({unit})")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[1].set_xlabel("station in lap s (m)")
    fig.suptitle(_title(e, fig_label), fontsize=10)
    return _save(fig, folder, name)


def _speed_gap(e: EvalOutcome, human: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    assert e.trace is not None
    s, v = e.trace["station_in_lap"], e.trace["V"]
    gap = v - np.interp(s, human["s_m"], human["V_mean"])
    edges = np.arange(0.0, float(human["s_m"][-1]) + 50.0, 50.0)
    idx = np.digitize(s, edges)
    keep = np.unique(idx)
    return (
        np.array([np.mean(s[idx == b]) for b in keep]),
        np.array([np.mean(gap[idx == b]) for b in keep]),
    )


def fov_figure(r: StudyResults, folder: Path, name: str = "fig11_field_of_view.png") -> str | None:
    """Fig 11's question: where along the road is the agent too fast, and does a longer
    field of view change it? Agent V − expert mean V in 50 m bins, per variant, with the
    barricades of the training layout marked (an obstacle beyond 300 m is unseen)."""
    human = r.human_band
    variants = [
        (g, lbl)
        for g, lbl in (
            ("stochastic", "sensor 300 m (paper)"),
            ("fov-long", "sensor 600 m"),
            ("fov-lookahead", "300 m + look-ahead features"),
        )
    ]
    found = [(first_eval(r, g, "deterministic"), lbl) for g, lbl in variants]
    found = [(e, lbl) for e, lbl in found if e is not None]
    if human is None or not found:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(11, 4))
    for e, lbl in found:
        s, gap = _speed_gap(e, human)
        ax.plot(
            s,
            gap,
            lw=1.2,
            label=f"{lbl}: bias {e.summary.get('speed_bias_kmh', float('nan')):+.1f} km/h",
        )
    for k, st in enumerate(_barricade_stations()):
        ax.axvline(
            st, color="grey", lw=0.6, ls=":", label="barricade (paper17)" if k == 0 else None
        )
    ax.axhline(0.0, color="black", lw=0.8)
    ax.set_xlabel("station in lap s (m)")
    ax.set_ylabel("agent V − expert V (km/h)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    ax.set_title(
        "Speed bias along the road by field of view (deterministic driving, first seed; "
        "synthetic expert)",
        fontsize=10,
    )
    return _save(fig, folder, name)


def _barricade_stations() -> list[float]:
    try:
        import workers.sim as sim

        return [float(x) for x in sim.get_layout("paper17", "paper").stations_m]
    except Exception:
        return []


def generalization_figure(
    r: StudyResults, folder: Path, name: str = "generalization.png"
) -> str | None:
    """Share of the new road's barricades passed (met + never reached), per agent group,
    layout and mode."""
    rows: dict[tuple[str, str, str], list[int]] = {}
    for e in r.evaluations:
        if e.stage != "generalize" or e.error or e.summary.get("barricades_total") is None:
            continue
        key = (e.training.rsplit("-s", 1)[0], e.mode, str(e.layout))
        t = rows.setdefault(key, [0, 0])
        t[0] += int(e.summary.get("barricades_passed") or 0)
        # Over the road's barricades: those met and those a drive ended before reaching.
        t[1] += int(e.summary["barricades_total"]) + int(e.summary.get("barricades_missed") or 0)
    if not rows:
        return None
    plt = _plt()
    keys = sorted(rows)
    fig, ax = plt.subplots(figsize=(11, 4))
    share = [rows[k][0] / rows[k][1] if rows[k][1] else 0.0 for k in keys]
    ax.bar(range(len(keys)), share, color=["tab:green" if s >= 0.95 else "tab:red" for s in share])
    ax.axhline(0.95, color="black", ls="--", lw=0.8, label="issue 14 goal: 95 %")
    ax.set_xticks(range(len(keys)))
    ax.set_xticklabels([f"{g}\n{m[:5]}\n{lay}" for g, m, lay in keys], fontsize=7)
    ax.set_ylabel("barricades passed / on the road")
    ax.set_ylim(0, 1.05)
    ax.legend(fontsize=8)
    ax.set_title(
        f"Generalization on {r.profile.get('gen_track')} (all layout seeds pooled)", fontsize=10
    )
    return _save(fig, folder, name)


def curvature_figure(
    r: StudyResults, folder: Path, name: str = "collisions_curvature.png"
) -> str | None:
    """Each barricade reached on the new roads, passed or hit, and each drive that left the
    road, at the local |curvature| there (`workers.pipeline.barricades`)."""
    passed, hit, left = [], [], []
    for e in r.evaluations:
        if e.stage != "generalize" or e.error:
            continue
        for b in e.barricades:
            k = b.get("curvature_1pm")
            if k is None:
                continue
            if b.get("hit"):
                hit.append(abs(float(k)))
            elif b.get("passed"):
                passed.append(abs(float(k)))
        for a in e.summary.get("attempts") or []:
            if a.get("reason") not in ("rounds_completed", "collision", None):
                left.append(abs(float(a["curvature_1pm"])))
    if not passed and not hit and not left:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4))
    rng = np.random.default_rng(0)
    groups = ((0, passed, "tab:green", "barricade passed"), (1, hit, "tab:red", "barricade hit"),
              (2, left, "black", "drive left the road"))  # fmt: skip
    for ys, xs, color, label in groups:
        ax.scatter(
            xs,
            ys + rng.uniform(-0.15, 0.15, len(xs)),
            s=10,
            color=color,
            alpha=0.6,
            label=f"{label} ({len(xs)})",
        )
    ax.set_yticks([0, 1, 2])
    ax.set_yticklabels(["passed", "hit", "left the road"])
    ax.set_xlabel("|curvature| at the barricade, or where the drive left the road (1/m)")
    ax.legend(fontsize=8)
    ax.set_title("Failures against curvature (generalization drives, all agents)", fontsize=10)
    return _save(fig, folder, name)


def ablation_figure(
    rows: list[dict[str, Any]], folder: Path, name: str = "ablations.png"
) -> str | None:
    """Speed bias and D in band per variant, mean and t interval over seeds."""
    rows = [x for x in rows if x.get("speed_bias_kmh") is not None]
    if not rows:
        return None
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    for ax, key, unit in ((axes[0], "speed_bias_kmh", "km/h"), (axes[1], "D_in_band", "share")):
        means = [x[key]["mean"] if x.get(key) else np.nan for x in rows]
        err = [
            [
                (x[key]["mean"] - x[key]["low"]) if x.get(key) and x[key]["low"] is not None else 0
                for x in rows
            ],
            [
                (x[key]["high"] - x[key]["mean"])
                if x.get(key) and x[key]["high"] is not None
                else 0
                for x in rows
            ],
        ]
        ax.bar(range(len(rows)), means, yerr=err, capsize=3, color="tab:purple")
        ax.set_xticks(range(len(rows)))
        ax.set_xticklabels([x["variant"] for x in rows], fontsize=7, rotation=20)
        ax.set_ylabel(f"{key} ({unit})")
        ax.grid(alpha=0.3, axis="y")
    fig.suptitle(
        "Ablations (stochastic reward; stochastic driving; mean and t 95 % over seeds)", fontsize=10
    )
    return _save(fig, folder, name)


def all_figures(
    r: StudyResults, folder: Path, ablation_rows: list[dict[str, Any]]
) -> dict[str, str | None]:
    """Every figure; key -> file name (None: not drawn, the data is missing)."""
    return {
        "fig7": agent_figure(
            r, "deterministic", "deterministic", folder, "fig7_deterministic_agent.png", "Fig 7"
        ),
        "fig8": comparison_figure(
            r, "deterministic", "deterministic", folder, "fig8_deterministic_vs_expert.png", "Fig 8"
        ),
        "fig9": agent_figure(
            r, "stochastic", "stochastic", folder, "fig9_stochastic_agent.png", "Fig 9"
        ),
        "fig10": comparison_figure(
            r, "stochastic", "stochastic", folder, "fig10_stochastic_vs_expert.png", "Fig 10"
        ),
        "fig11": fov_figure(r, folder),
        "generalization": generalization_figure(r, folder),
        "curvature": curvature_figure(r, folder),
        "ablations": ablation_figure(ablation_rows, folder),
    }
