"""The scorecard: one row per driver, the agent among the reference drivers, all scored by
the same code against the same expert.

Per row (`score_run`):
- `D_in_band_hetero`, `V_in_band_hetero`: share of the driver's points inside the expert's
  heteroscedastic 99 % band (the default measure); `D_in_band_paper`, `V_in_band_paper`:
  the same against the paper's homoscedastic band;
- `speed_bias_kmh`, `D_mae_m`, `V_mae_kmh`: against the expert's GP mean;
- `D_var_ratio_median`, `V_var_ratio_median` (+ `_in_range`, the share of s within
  0.5-2): the driver's lap-to-lap variance along s over the expert's (`workers.gp.measures`);
- `D_kl`, `V_kl`, `D_w2`, `V_w2`: the mean over s of KL(expert ‖ driver) and W2 between the
  two heteroscedastic GP fits (`workers.gp.similarity`); None for a static trace;
- `c2st_accuracy`, `c2st_ci95`: the automated Turing judge (`workers.gp.judge`) against a
  held-out expert session; 0.5 is indistinguishable;
- `collisions`, `rounds_completed`;
- `score`: mean of D_in_band_hetero, V_in_band_hetero and the judge's term
  clip(2 · (1 − accuracy), 0, 1) (1 at chance, 0 when every window gives the driver away);
  rows rank by (no collision first, score).

The reference rows do not depend on the agent: `reference_context` computes them once per
(track, layout, expert seed, rounds) and caches them under `cache_dir`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from workers.pipeline.cache import cache_dir as cache_folder
from workers.pipeline.references import DriverRun, ReferenceSet, static_runs

CACHE_VERSION = 2
ROW_KEYS = (
    "driver", "kind", "rounds_completed", "collisions", "D_in_band_hetero",
    "V_in_band_hetero", "D_in_band_paper", "V_in_band_paper", "speed_bias_kmh", "D_mae_m",
    "V_mae_kmh", "D_var_ratio_median", "V_var_ratio_median", "D_var_ratio_in_range",
    "V_var_ratio_in_range", "D_kl", "V_kl", "D_w2", "V_w2", "c2st_accuracy", "c2st_ci95",
    "c2st_channels", "score", "synthetic",
)  # fmt: skip


@dataclass
class ScorecardContext:
    """The expert's two fits, its fit session, the judge's reference, the reference rows."""

    hetero: Any  # DriverGP, noise="heteroscedastic" (the default measure)
    paper: Any  # DriverGP, noise="homoscedastic" (the paper's band)
    expert_fit: DriverRun
    judge_reference: DriverRun
    reference_rows: list[dict[str, Any]]
    track_length_m: float
    reference_runs: list[DriverRun] | None = None  # kept so the rows can be scored again

    def rescore(self) -> list[dict[str, Any]]:
        """Score the reference runs again (after a change of the measures), no driving."""
        if not self.reference_runs:
            raise ValueError("this context holds no reference runs; rebuild the cache")
        self.reference_rows = [score_run(r, self) for r in self.reference_runs]
        return self.reference_rows


def _num(x: Any) -> Any:
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


def score_run(run: DriverRun, ctx: ScorecardContext, seed: int = 0) -> dict[str, Any]:
    """One scorecard row for `run` (see the module doc for the keys)."""
    from workers.gp.driver import DriverGP
    from workers.gp.judge import Trace, c2st
    from workers.gp.measures import fraction_in_band, variance_ratio
    from workers.gp.similarity import compare

    length = ctx.track_length_m
    s, d, v, ids = run.station_in_lap, run.D, run.V, run.round_ids
    row: dict[str, Any] = {"driver": run.driver, "kind": run.kind,
                           "rounds_completed": run.rounds_completed,
                           "collisions": run.collisions, "synthetic": run.synthetic}  # fmt: skip
    if len(s) == 0:
        row.update({k: None for k in ROW_KEYS if k not in row})
        row["score"] = 0.0
        return row
    row["D_in_band_hetero"] = fraction_in_band(ctx.hetero.D_, s, d)
    row["V_in_band_hetero"] = fraction_in_band(ctx.hetero.V_, s, v)
    row["D_in_band_paper"] = fraction_in_band(ctx.paper.D_, s, d)
    row["V_in_band_paper"] = fraction_in_band(ctx.paper.V_, s, v)
    d_mean, _ = ctx.hetero.D_.predict(np.mod(s, length))
    v_mean, _ = ctx.hetero.V_.predict(np.mod(s, length))
    row["speed_bias_kmh"] = float(np.mean(v - v_mean))
    row["D_mae_m"] = float(np.mean(np.abs(d - d_mean)))
    row["V_mae_kmh"] = float(np.mean(np.abs(v - v_mean)))
    ex = ctx.expert_fit
    n_rounds = int(np.unique(ids).size)
    for name, y, ye in (("D", d, ex.D), ("V", v, ex.V)):
        if n_rounds >= 2:
            vr = variance_ratio((s, y, ids), (ex.station_in_lap, ye, ex.round_ids), length)
            row[f"{name}_var_ratio_median"] = vr.median
            row[f"{name}_var_ratio_in_range"] = vr.fraction_in_range
        else:
            row[f"{name}_var_ratio_median"] = row[f"{name}_var_ratio_in_range"] = None
    row.update({k: None for k in ("D_kl", "V_kl", "D_w2", "V_w2")})
    if n_rounds >= 2 and run.kind != "static":
        try:
            gp = DriverGP(length, noise="heteroscedastic").fit_arrays(s, d, v, ids)
            cmp = compare(ctx.hetero, gp)
            for name in ("D", "V"):
                row[f"{name}_kl"] = cmp[name].mean_kl
                row[f"{name}_w2"] = cmp[name].mean_w2
        except ValueError:
            pass  # a fit the data cannot support (e.g. rounds too short): no divergence
    try:
        trace = Trace(s, ids, run.channels())
        ref = ctx.judge_reference
        base = ctx.expert_fit
        judge = c2st(trace, Trace(ref.station_in_lap, ref.round_ids, ref.channels()),
                     Trace(base.station_in_lap, base.round_ids, base.channels()),
                     length, seed=seed)  # fmt: skip
        row["c2st_accuracy"] = judge.accuracy
        row["c2st_ci95"] = list(judge.ci95)
        row["c2st_channels"] = list(judge.channels)
    except ValueError:
        row["c2st_accuracy"] = row["c2st_ci95"] = row["c2st_channels"] = None
    row["score"] = composite_score(row)
    return {k: _num(row.get(k)) if k != "c2st_ci95" else row.get(k) for k in ROW_KEYS}


def composite_score(row: dict[str, Any]) -> float:
    acc = row.get("c2st_accuracy")
    judge = 0.0 if acc is None else float(np.clip(2.0 * (1.0 - acc), 0.0, 1.0))
    parts = [row.get("D_in_band_hetero") or 0.0, row.get("V_in_band_hetero") or 0.0, judge]
    return float(np.mean(parts))


def rank(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows sorted best first: no collision first, then by score; `rank` added (1 = best)."""

    def key(r: dict[str, Any]) -> tuple[bool, float]:
        failed = (r["collisions"] or 0) > 0 or not r["rounds_completed"]
        return failed, -(r["score"] or 0.0)

    ordered = sorted(rows, key=key)
    return [{**r, "rank": i + 1} for i, r in enumerate(ordered)]


def _cache_key(track: str, layout: str, layout_seed: int | None, expert_seed: int,
               rounds: int) -> str:  # fmt: skip
    return f"v{CACHE_VERSION}-{track}-{layout}-{layout_seed}-{expert_seed}-{rounds}"


def reference_context(
    track: str = "paper", layout: str = "paper17", layout_seed: int | None = None,
    expert_seed: int = 0, rounds: int = 7, cache_dir: str | Path | None = None,
    progress: Any = None,
) -> ScorecardContext:  # fmt: skip
    """The expert fits and the reference rows, from the cache or computed (and cached)."""
    from workers.gp.driver import DriverGP

    folder = Path(cache_dir) if cache_dir is not None else cache_folder("scorecard")
    key = _cache_key(track, layout, layout_seed, expert_seed, rounds)
    target = folder / key
    if (target / "rows.json").is_file():
        with np.load(target / "runs.npz") as z:
            arrays = {k: z[k] for k in z.files}
        meta = json.loads((target / "rows.json").read_text())
        runs = [
            DriverRun.from_arrays(arrays, f"ref{i}_", r["driver"], r["kind"])
            for i, r in enumerate(meta["rows"])
            if f"ref{i}_D" in arrays
        ]
        for run, r in zip(runs, meta["rows"], strict=False):
            run.collisions, run.rounds_completed = r["collisions"], r["rounds_completed"]
        return ScorecardContext(
            hetero=DriverGP.from_bytes((target / "hetero.gp").read_bytes()),
            paper=DriverGP.from_bytes((target / "paper.gp").read_bytes()),
            expert_fit=DriverRun.from_arrays(arrays, "fit_", meta["expert"], "expert-heldout"),
            judge_reference=DriverRun.from_arrays(
                arrays, "judge_", meta["expert"], "expert-heldout"
            ),
            reference_rows=meta["rows"],
            track_length_m=float(meta["track_length_m"]),
            reference_runs=runs,
        )
    from workers.pipeline.references import build_references

    refs: ReferenceSet = build_references(track, layout, layout_seed, expert_seed, rounds,
                                          progress)  # fmt: skip
    import workers.sim as sim

    length = float(sim.get_track(track).length_m)
    hetero = DriverGP(length, noise="heteroscedastic").fit(refs.expert_drives)
    paper = DriverGP(length, noise="homoscedastic").fit(refs.expert_drives)
    ctx = ScorecardContext(hetero, paper, refs.expert_fit, refs.judge_reference, [], length)
    drivers = refs.drivers + static_runs(hetero, rounds)
    ctx.reference_runs = drivers
    ctx.reference_rows = [score_run(r, ctx) for r in drivers]
    stored = {k: v for i, r in enumerate(drivers) for k, v in r.arrays(f"ref{i}_").items()}
    target.mkdir(parents=True, exist_ok=True)
    (target / "hetero.gp").write_bytes(hetero.to_bytes())
    (target / "paper.gp").write_bytes(paper.to_bytes())
    np.savez_compressed(target / "runs.npz", **refs.expert_fit.arrays("fit_"),
                        **refs.judge_reference.arrays("judge_"), **stored)  # fmt: skip
    tmp = target / "rows.json.tmp"
    tmp.write_text(json.dumps({"expert": refs.expert_fit.driver, "track_length_m": length,
                               "rows": ctx.reference_rows}, indent=1))  # fmt: skip
    tmp.replace(target / "rows.json")  # written last: its presence marks a complete cache
    return ctx


def scorecard(agent_runs: list[DriverRun], ctx: ScorecardContext) -> list[dict[str, Any]]:
    """Ranked rows: the agent runs scored now, the reference rows from the context."""
    return rank([score_run(r, ctx) for r in agent_runs] + list(ctx.reference_rows))


# ---------------------------------------------------------------------------- rendering
_TABLE = (
    ("rank", "#", "{:d}"), ("driver", "driver", "{}"), ("kind", "kind", "{}"),
    ("collisions", "coll", "{:d}"), ("D_in_band_hetero", "D band", "{:.1%}"),
    ("V_in_band_hetero", "V band", "{:.1%}"), ("D_in_band_paper", "D paper", "{:.1%}"),
    ("speed_bias_kmh", "V bias", "{:+.1f}"), ("D_var_ratio_median", "D var", "{:.2f}"),
    ("V_var_ratio_median", "V var", "{:.2f}"), ("c2st_accuracy", "judge", "{:.1%}"),
    ("score", "score", "{:.3f}"),
)  # fmt: skip


def table(rows: list[dict[str, Any]]) -> str:
    """A plain-text table of the scorecard, best first."""
    cells = [[h for _, h, _ in _TABLE]]
    for r in rows:
        line = []
        for key, _, fmt in _TABLE:
            val = r.get(key)
            line.append("-" if val is None else fmt.format(val))
        cells.append(line)
    widths = [max(len(c[i]) for c in cells) for i in range(len(_TABLE))]
    out = ["  ".join(c.ljust(w) for c, w in zip(line, widths, strict=True)) for line in cells]
    out.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(out) + "\n(synthetic reference drivers; judge: 50 % = indistinguishable)"


def scorecard_png(rows: list[dict[str, Any]], path: str | Path, title: str = "") -> Path:
    """Grouped bars per driver: D band, V band, judge term, score."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [f"{r['driver']} [{r['kind']}]" for r in rows]
    keys = (("D_in_band_hetero", "D in hetero band"), ("V_in_band_hetero", "V in hetero band"),
            ("c2st_accuracy", "judge accuracy"), ("score", "score"))  # fmt: skip
    y = np.arange(len(rows))
    fig, ax = plt.subplots(figsize=(10, 0.45 * len(rows) + 1.6))
    h = 0.2
    for i, (key, label) in enumerate(keys):
        vals = [r.get(key) if r.get(key) is not None else 0.0 for r in rows]
        ax.barh(y + (i - 1.5) * h, vals, height=h, label=label)
    ax.axvline(0.5, color="k", lw=0.6, ls=":")
    ax.set_yticks(y, names, fontsize=8)
    ax.invert_yaxis()
    ax.set_xlim(0, 1)
    ax.set_xlabel("fraction (judge: 0.5 = indistinguishable from the expert)")
    ax.set_title(title or "scorecard (reference drivers are synthetic data)", fontsize=10)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


# ------------------------------------------------------------------- evaluation hook
FLAT_KEYS = ("D_in_band_hetero", "V_in_band_hetero", "D_var_ratio_median",
             "V_var_ratio_median", "c2st_accuracy")  # fmt: skip


def evaluation_scorecard(
    evaluations: list[tuple[str, Any]],
    track: str,
    layout: str,
    layout_seed: int | None,
    expert_seed: int = 0,
    rounds: int = 7,
    cache_dir: str | Path | None = None,
    progress: Any = None,
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Score evaluated agents among the reference drivers.

    `evaluations`: (driver name, EvalResult of `workers.pipeline.evaluation`) pairs; the
    first is the headline one, whose row's FLAT_KEYS are returned flat (plus `scorecard`,
    the ranked rows, in the returned list). The reference drivers drive the same track and
    layout, `rounds` rounds each, cached per (track, layout, expert seed, rounds).
    """
    from workers.pipeline.references import run_from_trace

    ctx = reference_context(track, layout, layout_seed, expert_seed, rounds, cache_dir,
                            progress)  # fmt: skip
    runs = [
        run_from_trace(r.trace, r.attempt, name, r.collisions, r.rounds_completed)
        for name, r in evaluations
    ]
    rows = scorecard(runs, ctx)
    head = next(r for r in rows if r["driver"] == runs[0].driver)
    return {k: head.get(k) for k in FLAT_KEYS}, rows
