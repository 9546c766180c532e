"""The report's summary in Markdown (DIR/report.md): what the README's results section is.

Made from report.json alone, so a committed report renders again without its study
(`drivelab reproduce --out DIR --report-only` rewrites it from DIR/results.json, and
`render_markdown(json.load(...))` from a report.json). Every number is the report's.
"""

from __future__ import annotations

from typing import Any

from workers.reproduce.report import TABLE_KEYS
from workers.reproduce.stats import fmt_interval

REPORT_MD = "report.md"
# The per-variant tables' columns here: the paper's measures (the report's TABLE_KEYS has
# the scorecard's too, which the compare profile does not measure).
MD_COLUMNS = ("rounds_completed", "collisions", "D_in_band", "V_in_band", "speed_bias_kmh",
              "D_var_ratio_median", "V_var_ratio_median")  # fmt: skip
MD_KEYS = tuple(k for k in TABLE_KEYS if k[0] in MD_COLUMNS)
AGREES = {True: "yes", False: "no", None: "—"}
SETTLED = {True: "yes", False: "no (all of it disagrees)", None: "no (spans both sides)"}


def _cell(text: Any) -> str:
    """A table cell: pipes would end it early, newlines would end the row."""
    return str("—" if text is None else text).replace("|", "\\|").replace("\n", " ")


def _row(cells: list[Any]) -> str:
    return "| " + " | ".join(_cell(c) for c in cells) + " |"


def _table(head: list[str], rows: list[list[Any]]) -> list[str]:
    return [_row(head), _row(["---"] * len(head)), *(_row(r) for r in rows)]


def _short(iv: dict[str, Any] | None, unit: str) -> str:
    """`mean [low, high]`, without the seed count that the table's column already gives."""
    if iv is None or iv.get("mean") is None:
        return "—"
    return fmt_interval(iv, unit, 2).split(" (n = ")[0]


def claims_table(claims: list[dict[str, Any]]) -> list[str]:
    rows = []
    for c in claims:
        if c["status"] == "measured":
            ours, agrees = c.get("text"), AGREES[c.get("supports")]
            settled = "—" if c.get("supports") is None else SETTLED[c.get("shown")]
        else:
            ours, agrees, settled = c["status"], "—", "—"
        rows.append([f"`{c['id']}`: {c['paper_claim']}", c["paper_value"], ours, agrees, settled])
    head = ["claim (the paper)", "the paper's value",
            "ours: mean [Student's t 95 % over the seeds]", "agrees (mean)",
            "settled by the interval"]  # fmt: skip
    return _table(head, rows)


def variant_table(rows: list[dict[str, Any]]) -> list[str]:
    if not rows:
        return ["Not run in this profile."]
    body = [
        [r["variant"], r["mode"], r["seeds"], *(_short(r.get(k), u) for k, _, u in MD_KEYS)]
        for r in rows
    ]
    return _table(["variant", "driving", "seeds", *(n for _, n, _ in MD_KEYS)], body)


GEN_SHARE_HEADS = ("barricades passed / met", "passed / on the road (met + never reached)")


def gen_shares(row: dict[str, Any]) -> tuple[str, str]:
    """A generalization row's passed barricades over those met, and over the road's (met +
    never reached, "—" for results stored without `barricades_missed`)."""

    def share(n: int, d: int) -> str:
        return f"{n} / {d}" + (f" ({100 * n / d:.1f} %)" if d else "")

    met = share(row["passed"], row["total"])
    missed = row.get("missed")
    return met, "—" if missed is None else share(row["passed"], row["total"] + missed)


LEFT_ROAD_HEAD = "left the road (median |κ| there)"


def left_road_text(row: dict[str, Any]) -> str:
    """How many drives of a generalization row left the road, and how curved it was there."""
    k = row.get("left_road_curvature_1pm")
    return f"{row.get('left_road', 0)}" + (f" ({k:.4f} 1/m)" if k is not None else "")


def generalization_rows(rows: list[dict[str, Any]]) -> list[str]:
    if not rows:
        return ["No generalization drives."]
    body = []
    for r in rows:
        body.append([r["variant"], r["mode"], r["layout"], r["drives"], *gen_shares(r), r["hit"],
                     left_road_text(r), r["errors"]])  # fmt: skip
    head = ["agent", "driving", "layout", "drives", *GEN_SHARE_HEADS, "hit", LEFT_ROAD_HEAD,
            "errors"]  # fmt: skip
    return _table(head, body)


def render_markdown(doc: dict[str, Any]) -> str:
    p, t = doc["profile"], doc["tables"]
    stages = ", ".join(f"{k} {v:.0f} s" for k, v in doc["stage_seconds"].items())
    lines = [
        f"# Reproducing the paper: profile `{p['name']}`",
        "",
        f"**Synthetic data.** {doc['data_note']}.",
        "",
        "```bash",
        doc["command"],
        "```",
        "",
        f"Made {doc['made_at']}, executor {doc['executor']}, wall time "
        f"{doc['total_seconds']:.0f} s ({stages}). Profile: {p['description']}.",
        "",
        "## The paper's claims beside our numbers",
        "",
        *claims_table(doc["claims"]),
        "",
        f"## Deterministic vs stochastic agent (Figs 7-10), own road, {p['eval_rounds']} rounds",
        "",
        *variant_table(t["main"]),
        "",
        "## Field of view (Fig 11), deterministic driving",
        "",
        *variant_table(t["field_of_view"]),
        "",
        "## Ablations, stochastic driving",
        "",
        *variant_table(t["ablations"]),
        "",
        f"## Generalization on {p['gen_track']}",
        "",
        *generalization_rows(t["generalization"]),
        "",
    ]
    if doc.get("skipped"):
        lines += ["## Not run", "", *(f"- `{g}`: {why}" for g, why in doc["skipped"].items()), ""]
    if doc.get("errors"):
        lines += ["## Errors", "", *(f"- `{x['id']}`: {x['error']}" for x in doc["errors"]), ""]
    lines.append(
        "Intervals: Student's t 95 % over the seeds (none with one seed). Every number: "
        "report.json beside this file."
    )
    return "\n".join(lines) + "\n"
