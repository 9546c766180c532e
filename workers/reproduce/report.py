"""The study's report: DIR/report.html (self-contained: its PNGs lie beside it),
DIR/report.json (the claims, the tables, the timings), DIR/report.md (the summary that the
README quotes: `workers/reproduce/summary.py`), DIR/*.png.

The paper's figures are not available as images: each of ours stands beside a description
of the paper's. Every number comes from the `StudyResults` of the run that made it;
the data is synthetic (the synthetic expert) and the page says so at the top.
"""

from __future__ import annotations

import html
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from workers.pipeline.report import json_safe
from workers.reproduce import claims as claims_mod
from workers.reproduce.figures import all_figures
from workers.reproduce.plan import ABLATIONS, GROUPS, MODES
from workers.reproduce.results import StudyResults
from workers.reproduce.stats import fmt_interval, seed_interval

REPORT_HTML, REPORT_JSON = "report.html", "report.json"
TABLE_KEYS: tuple[tuple[str, str, str], ...] = (
    ("rounds_completed", "rounds", ""),
    ("collisions", "collisions", ""),
    ("D_in_band", "D in band", "%"),
    ("V_in_band", "V in band", "%"),
    ("speed_bias_kmh", "speed bias", "km/h"),
    ("D_mae_m", "D gap", "m"),
    ("V_mae_kmh", "V gap", "km/h"),
    ("D_var_ratio_median", "D var ratio", ""),
    ("V_var_ratio_median", "V var ratio", ""),
    ("D_mean_kl", "D KL", ""),
    ("V_mean_kl", "V KL", ""),
    ("D_in_band_hetero", "D hetero band", "%"),
    ("V_in_band_hetero", "V hetero band", "%"),
    ("c2st_accuracy", "judge", "%"),
    ("score", "score", ""),
)

PAPER_FIGURES: dict[str, tuple[str, str]] = {
    "fig7": (
        "Fig 7 (paper)",
        "Agent driving with the deterministic reward: D(s) (a) and V(s) (b) "
        "of 7 rounds after training in red, the agent's GP mean (orange line) and 99 % "
        "band (shaded). The rounds lie nearly on top of each other: the agent converged "
        "to a deterministic behaviour with minimal fluctuations.",
    ),
    "fig8": (
        "Fig 8 (paper)",
        "Agent vs human expert, deterministic reward: GP means and 99 % "
        "bands of both. Track position is recovered well; the agent's speed lies above "
        "the expert's (speed overestimated).",
    ),
    "fig9": (
        "Fig 9 (paper)",
        "Agent driving with the stochastic reward (and the 3-Gaussian "
        "policy): 7 rounds in red with the agent's GP mean and 99 % band. The rounds "
        "spread, as the expert's do.",
    ),
    "fig10": (
        "Fig 10 (paper)",
        "Agent vs expert, stochastic reward: as Fig 8; the agent still "
        "overestimates speed, but its distribution reproduces the expert's better.",
    ),
    "fig11": (
        "Fig 11 (paper)",
        "A sketch, not data: two similar curves, one with an obstacle "
        "just beyond the agent's 300 m field of view (black circle). Inside the field of "
        "view both states are identical, so the agent learns one speed for both; a human "
        "glances ahead. The paper's explanation of the speed overestimate, untested there.",
    ),
    "generalization": (
        "Generalization (paper, Videos 2-3)",
        "On a new 3.14 km road with three "
        "obstacle distributions (alternating every 50 m; gaps ~ N(100 m, 10 m); "
        "clusters of 2-4) the stochastic agent drove human-like and avoided "
        "the obstacles, except where they stood in high-curvature sections. "
        "No numbers are given.",
    ),
    "curvature": (
        "Failures vs curvature (paper: text only)",
        "The paper reports that the "
        "failures were at barricades in sharp curves; our plot shows every barricade "
        "reached with its local curvature.",
    ),
    "ablations": (
        "Ablations (not in the paper)",
        "The paper says a single Gaussian gave "
        "similar speed results to the mixture; the other ablations are the issue's.",
    ),
}


def summary_table(
    r: StudyResults, groups: tuple[str, ...], mode_filter: tuple[str, ...] = MODES
) -> list[dict[str, Any]]:
    """One row per (group, mode): each key's mean and t interval over the seeds."""
    rows = []
    for g in groups:
        for mode in mode_filter:
            evs = r.evals(group=g, mode=mode, stage="evaluate")
            if not evs:
                continue
            row: dict[str, Any] = {"variant": g, "mode": mode, "seeds": len(evs)}
            for key, _, _ in TABLE_KEYS:
                row[key] = seed_interval([claims_mod._lookup(e.summary, key) for e in evs])
            rows.append(row)
    return rows


def generalization_table(r: StudyResults) -> list[dict[str, Any]]:
    rows: dict[tuple[str, str, str], dict[str, Any]] = {}
    for e in r.evaluations:
        if e.stage != "generalize":
            continue
        key = (claims_mod.group_of(e), e.mode, str(e.layout))
        row = rows.setdefault(
            key,
            {
                "variant": key[0],
                "mode": key[1],
                "layout": key[2],
                "drives": 0,
                "errors": 0,
                "total": 0,
                "passed": 0,
                "hit": 0,
                "missed": 0,  # None once a drive stored without `barricades_missed`
                "collisions": 0,
                "left_road": 0,  # drives that ended off the road (or too slow, wrong way)
                "left_road_curvature_1pm": [],  # |κ| where they did; the median, at the end
            },
        )
        row["drives"] += 1
        if e.error:
            row["errors"] += 1
            row["error"] = e.error
            continue
        for k in ("total", "passed", "hit"):
            row[k] += int(e.summary.get(f"barricades_{k}") or 0)
        missed = e.summary.get("barricades_missed")
        row["missed"] = None if missed is None or row["missed"] is None else row["missed"] + missed
        row["collisions"] += int(e.summary.get("collisions") or 0)
        for a in e.summary.get("attempts") or []:
            if a.get("reason") not in ("rounds_completed", "collision", None):
                row["left_road"] += 1
                row["left_road_curvature_1pm"].append(abs(float(a["curvature_1pm"])))
    for row in rows.values():
        ks = row["left_road_curvature_1pm"]
        row["left_road_curvature_1pm"] = float(np.median(ks)) if ks else None
    return [rows[k] for k in sorted(rows)]


def skipped_groups(r: StudyResults) -> dict[str, str]:
    out: dict[str, str] = {}
    for t in r.plan["trainings"]:
        if t.get("skipped"):
            out.setdefault(t["group"], t["skipped"])
        elif t["group"] not in out:
            done = r.trainings.get(t["id"])
            if done is None:
                out.setdefault(t["group"], "not in this profile's run")
    # A group that ran for some seed is not skipped.
    ran = {t["group"] for t in r.plan["trainings"] if t["id"] in r.trainings}
    return {g: why for g, why in out.items() if g not in ran}


def write_report(
    r: StudyResults, out: Path, command: str, estimate: dict[str, Any] | None = None
) -> dict[str, Any]:
    out.mkdir(parents=True, exist_ok=True)
    skipped = skipped_groups(r)
    for g in GROUPS:
        if g not in {t["group"] for t in r.plan["trainings"]}:
            skipped.setdefault(g, f"not in the {r.profile['name']} profile")
    main = summary_table(r, ("deterministic", "stochastic"))
    fov = summary_table(r, ("stochastic", "fov-long", "fov-lookahead"), ("deterministic",))
    abl = summary_table(r, ("stochastic", *ABLATIONS), ("stochastic",))
    gen = generalization_table(r)
    figures = all_figures(r, out, abl)
    claims = claims_mod.evaluate_claims(r, command, skipped)
    errors = [{"id": t.id, "error": t.error} for t in r.trainings.values() if t.error]
    errors += [{"id": e.id, "error": e.error} for e in r.evaluations if e.error]
    doc = {
        "title": "drivelab reproduce: Emuna, Borowsky, Biess — human-like driving policies",
        "profile": r.profile,
        "command": command,
        "executor": r.executor,
        "synthetic": r.synthetic,
        "data_note": "the expert and the participants are the synthetic driver model "
        "(workers/human): synthetic data, not people",
        "made_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "claims": claims,
        "tables": {"main": main, "field_of_view": fov, "ablations": abl, "generalization": gen},
        "figures": figures,
        "stage_seconds": r.stage_seconds,
        "total_seconds": sum(r.stage_seconds.values()),
        "trainings": {k: v.__dict__ for k, v in r.trainings.items()},
        "skipped": skipped,
        "errors": errors,
        "notes": r.notes,
        "estimate": estimate,
    }
    doc = json_safe(doc)
    (out / REPORT_JSON).write_text(json.dumps(doc, indent=1))
    (out / REPORT_HTML).write_text(render_html(doc))
    from workers.reproduce.summary import REPORT_MD, render_markdown  # it reads TABLE_KEYS

    (out / REPORT_MD).write_text(render_markdown(doc))
    return doc


# -- HTML --------------------------------------------------------------------------------

CSS = """
body{font:14px/1.45 system-ui,sans-serif;max-width:1200px;margin:1.5em auto;padding:0 1em}
table{border-collapse:collapse;margin:.5em 0 1.5em;font-size:13px}
td,th{border:1px solid #ccc;padding:3px 6px;vertical-align:top}th{background:#f3f3f3}
.synthetic{background:#fff4d6;border:1px solid #e0b84c;padding:.5em 1em}
.pair{display:grid;grid-template-columns:1fr 2fr;gap:1em;margin-bottom:1.5em}
.paper{background:#f6f6f6;padding:.6em 1em;border-left:4px solid #999}
img{max-width:100%;border:1px solid #ddd}.yes{color:#176d2c}.no{color:#b3261e}.na{color:#777}
"""


def _e(x: Any) -> str:
    return html.escape("" if x is None else str(x))


def _cell(iv: Any, unit: str) -> str:
    if iv is None:
        return "—"
    return _e(fmt_interval(iv, unit))


def _table(rows: list[dict[str, Any]], lead: tuple[str, ...]) -> str:
    if not rows:
        return "<p class=na>not run in this profile.</p>"
    keys = [(k, n, u) for k, n, u in TABLE_KEYS if any(r.get(k) for r in rows)]
    head = "".join(f"<th>{_e(x)}</th>" for x in lead) + "".join(
        f"<th>{_e(n)}</th>" for _, n, _ in keys
    )
    body = ""
    for r in rows:
        body += "<tr>" + "".join(f"<td>{_e(r.get(x))}</td>" for x in lead)
        body += "".join(f"<td>{_cell(r.get(k), u)}</td>" for k, _, u in keys) + "</tr>"
    return f"<table><tr>{head}</tr>{body}</table>"


def _claims(claims: list[dict[str, Any]]) -> str:
    out = (
        "<table><tr><th>id</th><th>the paper</th><th>paper's value</th><th>ours (mean "
        "[t 95 % over seeds])</th><th>agrees? (the mean; and the interval)</th>"
        "<th>figure</th></tr>"
    )
    for c in claims:
        if c["status"] == "measured":
            ours = _e(c.get("text"))
            agree = {True: "<span class=yes>yes</span>", False: "<span class=no>no</span>"}.get(
                c["supports"], "<span class=na>—</span>"
            )
            if c["supports"] is not None:
                agree += {True: " <small>(shown: the whole interval)</small>",
                          False: " <small>(the whole interval disagrees)</small>"}.get(
                    c.get("shown"), " <small>(not shown: the interval spans both sides, "
                    "or one seed)</small>")  # fmt: skip
        else:
            ours, agree = f"<span class=na>{_e(c['status'])}</span>", "<span class=na>—</span>"
        fig = f"<a href='{_e(c['figure'])}'>{_e(c['figure'])}</a>" if c.get("figure") else "—"
        out += (
            f"<tr><td>{_e(c['id'])}</td><td>{_e(c['paper_claim'])}</td>"
            f"<td>{_e(c['paper_value'])}</td><td>{ours}<br><small>{_e(c['note'])}</small></td>"
            f"<td>{agree}</td><td>{fig}</td></tr>"
        )
    return out + "</table>"


def _gen_table(rows: list[dict[str, Any]]) -> str:
    if not rows:
        return "<p class=na>no generalization drives.</p>"
    from workers.reproduce.summary import (
        GEN_SHARE_HEADS,
        LEFT_ROAD_HEAD,
        gen_shares,
        left_road_text,
    )

    heads = "".join(f"<th>{_e(h)}</th>" for h in GEN_SHARE_HEADS)
    out = (
        "<table><tr><th>agent</th><th>mode</th><th>layout</th><th>drives</th>"
        f"{heads}<th>hit</th><th>{_e(LEFT_ROAD_HEAD)}</th><th>errors</th></tr>"
    )
    for r in rows:
        met, road = gen_shares(r)
        err = _e(r.get("error", "")) if r["errors"] else ""
        out += (
            f"<tr><td>{_e(r['variant'])}</td><td>{_e(r['mode'])}</td><td>{_e(r['layout'])}"
            f"</td><td>{r['drives']}</td><td>{met}</td><td>{road}</td><td>{r['hit']}</td>"
            f"<td>{_e(left_road_text(r))}</td>"
            f"<td>{r['errors']} <small>{err}</small></td></tr>"
        )
    return out + "</table>"


def _trainings(trainings: dict[str, dict[str, Any]]) -> str:
    if not trainings:
        return "<p class=na>no trainings.</p>"
    out = "<table><tr><th>training</th><th>env steps</th><th>minutes</th><th>made by</th></tr>"
    for tid in sorted(trainings):
        t = trainings[tid]
        made = f"failed: {t['error']}" if t.get("error") else (t.get("source") or "this run")
        out += (
            f"<tr><td>{_e(tid)}</td><td>{int(t.get('steps') or 0):,}</td>"
            f"<td>{float(t.get('seconds') or 0) / 60:.1f}</td><td>{_e(made)}</td></tr>"
        )
    return out + "</table>"


def _figures(doc: dict[str, Any]) -> str:
    out = ""
    for key, (title, text) in PAPER_FIGURES.items():
        name = doc["figures"].get(key)
        ours = (
            f"<img src='{_e(name)}' alt='{_e(key)}'>"
            if name
            else "<p class=na>not drawn: the drives it needs did not happen in this run "
            "(see skipped and errors).</p>"
        )
        out += (
            f"<div class=pair><div class=paper><b>{_e(title)}</b> (not available as an "
            f"image)<p>{_e(text)}</p></div><div><b>ours</b>{ours}</div></div>"
        )
    return out


def render_html(doc: dict[str, Any]) -> str:
    p = doc["profile"]
    est = doc.get("estimate")
    est_html = ""
    if est:
        stages = ", ".join(
            f"{k} {v / 3600:.1f} h" for k, v in est["stages_s"].items() if v is not None
        )
        t = est.get("total_s")
        total = f"{t / 3600:.1f} h ({t / 86400:.1f} days)" if t else "unknown"
        rt = est["rates"]
        rates = "; ".join(
            f"{label} {rt[k] * scale:.1f} {unit}"
            for k, label, scale, unit in (
                ("demo_s_per_round", "demos", 1, "s per round"),
                ("fit_s_per_expert_round", "GP fit", 1, "s per expert round"),
                ("train_steps_per_s", "training", 1, "env steps/s"),
                ("eval_s_per_step", "evaluation", 1000, "ms per step"),
            )
            if rt.get(k) is not None
        )
        est_html = (
            f"<p><b>Estimate</b> (not a measured run) of the <code>paper</code> profile at "
            f"the rates of this run: {total} ({_e(stages)}; {est['trainings']} trainings, "
            f"{est['training_steps']:,} steps; rates: {_e(rates)}).</p>"
        )
    stages = ", ".join(f"{_e(k)} {v:.0f} s" for k, v in doc["stage_seconds"].items())
    skipped = "".join(f"<li><b>{_e(g)}</b>: {_e(why)}</li>" for g, why in doc["skipped"].items())
    errors = "".join(f"<li><b>{_e(x['id'])}</b>: {_e(x['error'])}</li>" for x in doc["errors"])
    notes = "".join(f"<li>{_e(n)}</li>" for n in doc["notes"])
    t, lead = doc["tables"], ("variant", "mode", "seeds")
    return f"""<!doctype html><html lang=en><head><meta charset=utf-8>
<title>{_e(doc["title"])} ({_e(p["name"])})</title><link rel=icon href="data:,">
<style>{CSS}</style></head><body>
<h1>Reproducing the paper — profile <code>{_e(p["name"])}</code></h1>
<p class=synthetic><b>Synthetic data.</b> {_e(doc["data_note"])}.
Profile: {_e(p["description"])}.</p>
<p>Command: <code>{_e(doc["command"])}</code> · executor: {_e(doc["executor"])} ·
made {_e(doc["made_at"])} · wall time {doc["total_seconds"]:.0f} s ({stages}).</p>
{est_html}
<h2>The paper's claims beside our numbers</h2>{_claims(doc["claims"])}
<h2>Figures: the paper's (described) beside ours</h2>{_figures(doc)}
<h2>Trainings</h2>{_trainings(doc["trainings"])}
<h2>Deterministic vs stochastic agent (Figs 7-10), own road, {p["eval_rounds"]} rounds</h2>
{_table(t["main"], lead)}
<h2>Field of view (Fig 11), deterministic driving</h2>{_table(t["field_of_view"], lead)}
<h2>Ablations, stochastic driving</h2>{_table(t["ablations"], lead)}
<h2>Generalization on {_e(p["gen_track"])}</h2>{_gen_table(doc["tables"]["generalization"])}
<h2>Not run</h2><ul>{skipped or "<li>nothing</li>"}</ul>
<h2>Errors</h2><ul>{errors or "<li>none</li>"}</ul>
<h2>Notes</h2><ul>{notes}</ul>
<p><small>report.json holds every number of this page. Measures: README, "Measures and the
scorecard". Intervals: Student's t 95 % over the seeds (none with one seed).</small></p>
</body></html>
"""
