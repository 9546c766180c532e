"""Every claim of the paper's Results, beside the number this study measured.

A claim is data (`CLAIMS`): the paper's words, its value (the paper gives figures, not
numbers, for most: then the value says what the figure shows), which figure, and how our
number is computed from a `StudyResults` (per seed, then the mean and the t interval over
the seeds). A claim whose experiment did not run says so, with the reason.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from workers.reproduce.results import EvalOutcome, StudyResults
from workers.reproduce.stats import fmt_interval, seed_interval

PerSeed = Callable[[StudyResults], dict[int, float | None]]


def _seed_of(training_id: str) -> int:
    return int(training_id.rsplit("-s", 1)[1])


def metric(group: str, mode: str, key: str, stage: str = "evaluate") -> PerSeed:
    """`key` of each seed's evaluation of `group` in `mode`."""

    def per_seed(r: StudyResults) -> dict[int, float | None]:
        out: dict[int, float | None] = {}
        for e in r.evals(group=group, mode=mode, stage=stage):
            out[_seed_of(e.training)] = _num(_lookup(e.summary, key))
        return out

    return per_seed


def _lookup(summary: dict[str, Any], key: str) -> Any:
    if key in summary:
        return summary[key]
    return (summary.get("gp_comparison") or {}).get(key)


def _num(v: Any) -> float | None:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def difference(
    a: PerSeed, b: PerSeed, transform: Callable[[float], float] | None = None
) -> PerSeed:
    """a - b on the seeds both have (paired: the same seed of two variants)."""

    def per_seed(r: StudyResults) -> dict[int, float | None]:
        va, vb = a(r), b(r)
        out: dict[int, float | None] = {}
        for seed in sorted(set(va) & set(vb)):
            x, y = va[seed], vb[seed]
            if x is None or y is None:
                continue
            out[seed] = (transform(x) - transform(y)) if transform else x - y
        return out

    return per_seed


# Points of an interval at which a claim's test is read (`shown`): its ends and between.
SHOWN_GRID = 1001
LOG_DISTANCE_CAP = 10.0  # |log2 variance ratio| at most: a ratio of 2^-10 or 2^10


def _log_distance(x: float) -> float:
    """|log2 ratio|: 0 when the agent's lap-to-lap variance equals the expert's."""
    # A variance of 2^-10 of the expert's or less (a deterministic policy's rounds differ by
    # float noise, 1e-30) reads as 10: else the noise, not the driving, sets the difference.
    return min(abs(math.log2(x)), LOG_DISTANCE_CAP) if x > 0 else LOG_DISTANCE_CAP


def barricade_share(group: str, what: str = "passed") -> PerSeed:
    """Per seed: barricades passed (or hit) / the road's barricades, pooled over the
    generalization drives of both driving modes (the paper does not say which mode drove
    its new roads). The road's barricades are those met plus those never reached because a
    drive ended first (`barricades_missed`); results stored before that key existed count
    only those met."""

    def per_seed(r: StudyResults) -> dict[int, float | None]:
        tot: dict[int, list[int]] = {}
        for e in r.evals(group=group, stage="generalize"):
            total = _num(e.summary.get("barricades_total"))
            part = _num(e.summary.get(f"barricades_{what}"))
            if total is None or part is None:
                continue
            missed = _num(e.summary.get("barricades_missed")) or 0
            t = tot.setdefault(_seed_of(e.training), [0, 0])
            t[0] += int(part)
            t[1] += int(total) + int(missed)
        return {s: (p / n if n else None) for s, (p, n) in tot.items()}

    return per_seed


def curvature_gap(groups: tuple[str, ...] = ("stochastic", "generalization")) -> PerSeed:
    """Per seed: median |κ| at the barricades hit minus at those passed (1/m), over the
    generalization drives of the agents in `groups`; > 0: hits are where the road curves."""

    def per_seed(r: StudyResults) -> dict[int, float | None]:
        hit: dict[int, list[float]] = {}
        passed: dict[int, list[float]] = {}
        for e in r.evaluations:
            if (
                e.stage != "generalize"
                or e.error
                or not any(e.training.startswith(f"{g}-s") for g in groups)
            ):
                continue
            seed = _seed_of(e.training)
            for b in e.barricades:
                k = _num(b.get("curvature_1pm"))
                if k is None:
                    continue
                if b.get("hit"):
                    hit.setdefault(seed, []).append(abs(k))
                elif b.get("passed"):
                    passed.setdefault(seed, []).append(abs(k))
                # neither: a barricade the drive never reached (it ended before)
        out: dict[int, float | None] = {}
        for seed in sorted(set(hit) | set(passed)):
            h, p = hit.get(seed, []), passed.get(seed, [])
            out[seed] = float(np.median(h) - np.median(p)) if h and p else None
        return out

    return per_seed


@dataclass(frozen=True)
class Claim:
    id: str
    paper_claim: str  # the paper's words (Results)
    paper_value: str  # what the paper reports: a number, or what its figure shows
    figure: str | None  # our PNG beside the paper's figure
    per_seed: PerSeed | None  # None: not measured by this study
    unit: str = ""
    supports: Callable[[float], bool] | None = None  # our mean agrees with the claim
    needs: tuple[str, ...] = ()  # training groups it needs
    note: str = ""


def fov_claim(claim_id: str, group: str, variant: str, how: str) -> Claim:
    """The Fig 11 hypothesis for one way of seeing farther: the speed bias of `group`
    minus the 300 m agent's with the same seed (both stochastic reward + mixture,
    deterministic driving); < 0 supports it."""
    return Claim(
        claim_id,
        f"The remaining speed difference results from the limited field of view (300 m){variant}.",
        "hypothesis (Fig 11), not tested in the paper",
        "fig11_field_of_view.png",
        difference(
            metric(group, "deterministic", "speed_bias_kmh"),
            metric("stochastic", "deterministic", "speed_bias_kmh"),
        ),
        "km/h",
        lambda x: x < 0,
        (group, "stochastic"),
        f"paired per seed: speed bias {how}; < 0 supports the hypothesis",
    )


CLAIMS: tuple[Claim, ...] = (
    Claim(
        "det_track_position",
        "Deterministic reward: the agent recovered track position well.",
        "qualitative (Fig 8a): the agent's D(s) mean lies inside the expert's 99 % band",
        "fig8_deterministic_vs_expert.png",
        metric("deterministic", "deterministic", "D_in_band"),
        "%",
        lambda x: x >= 0.9,
        ("deterministic",),
        "share of the agent's D points inside the expert's 99 % band (deterministic driving)",
    ),
    Claim(
        "det_speed_overestimate",
        "Deterministic reward: the agent tends to overestimate speed.",
        "qualitative (Fig 8b): agent speed above the expert's, not quantified",
        "fig8_deterministic_vs_expert.png",
        metric("deterministic", "deterministic", "speed_bias_kmh"),
        "km/h",
        lambda x: x > 0,
        ("deterministic",),
        "mean of agent V − expert GP mean V at the same s",
    ),
    Claim(
        "det_minimal_fluctuations",
        "Deterministic reward: the agent converged to a deterministic behaviour with minimal "
        "fluctuations.",
        "qualitative (Fig 7): 7 rounds nearly on top of each other",
        "fig7_deterministic_agent.png",
        metric("deterministic", "deterministic", "D_var_ratio_median"),
        "",
        lambda x: x < 0.5,
        ("deterministic",),
        "median over s of the agent's lap-to-lap variance of D over the expert's",
    ),
    Claim(
        "stoch_speed_overestimate",
        "Stochastic reward + mixture: as before, the agent overestimated speed.",
        "qualitative (Fig 10b): agent speed above the expert's",
        "fig10_stochastic_vs_expert.png",
        metric("stochastic", "stochastic", "speed_bias_kmh"),
        "km/h",
        lambda x: x > 0,
        ("stochastic",),
        "stochastic driving of the stochastic-reward agent",
    ),
    Claim(
        "stoch_variability_D",
        "The stochastic reward and the MDN reproduce the expert distribution better "
        "(variance of D).",
        "qualitative (Fig 10a vs 8a): a wider agent band, closer to the expert's",
        "fig9_stochastic_agent.png",
        difference(
            metric("stochastic", "stochastic", "D_var_ratio_median"),
            metric("deterministic", "deterministic", "D_var_ratio_median"),
            _log_distance,
        ),
        "",
        lambda x: x < 0,
        ("deterministic", "stochastic"),
        "paired per seed: |log2 variance ratio| of the stochastic agent minus that of the "
        "deterministic agent; < 0: the stochastic one is closer to the expert's variability",
    ),
    Claim(
        "stoch_variability_V",
        "The stochastic reward and the MDN reproduce the expert distribution better "
        "(variance of V).",
        "qualitative (Fig 10b vs 8b)",
        "fig9_stochastic_agent.png",
        difference(
            metric("stochastic", "stochastic", "V_var_ratio_median"),
            metric("deterministic", "deterministic", "V_var_ratio_median"),
            _log_distance,
        ),
        "",
        lambda x: x < 0,
        ("deterministic", "stochastic"),
        "as for D, with the speed V",
    ),
    Claim(
        "stoch_divergence_V",
        "The stochastic agent's distribution is closer to the expert's (divergence).",
        "qualitative (Fig 10 vs 8)",
        "fig10_stochastic_vs_expert.png",
        difference(
            metric("stochastic", "stochastic", "V_mean_kl"),
            metric("deterministic", "deterministic", "V_mean_kl"),
        ),
        "",
        lambda x: x < 0,
        ("deterministic", "stochastic"),
        "paired per seed: mean over s of KL(expert ‖ agent) of the V GPs, stochastic minus "
        "deterministic agent (needs 2 completed rounds for the agent's GP)",
    ),
    Claim(
        "mixture_similar_speed",
        "A Gaussian mixture model for the policy led to similar results (the speed "
        "overestimate is not the single Gaussian's).",
        "qualitative: similar speed overestimate with one Gaussian and with the mixture",
        "ablations.png",
        difference(
            metric("abl-gaussian", "stochastic", "speed_bias_kmh"),
            metric("stochastic", "stochastic", "speed_bias_kmh"),
        ),
        "km/h",
        lambda x: abs(x) < 2.0,
        ("abl-gaussian", "stochastic"),
        "paired per seed: speed bias of the single-Gaussian agent minus the mixture agent "
        "(both stochastic reward)",
    ),
    fov_claim(
        "fov_speed_bias",
        "fov-long",
        "",
        "with a 600 m sensor minus with 300 m",
    ),
    fov_claim(
        "fov_lookahead_speed_bias",
        "fov-lookahead",
        ": knowing the road beyond the sensor (look-ahead features)",
        "with the look-ahead features (the curvature and the next barricade beyond the "
        "300 m sensor) minus without",
    ),
    Claim(
        "gen_stochastic_avoids_all",
        "On a new road with a new obstacle distribution, the stochastic-reward agent avoided "
        "all obstacles.",
        "all obstacles avoided (Video 2)",
        "generalization.png",
        barricade_share("stochastic"),
        "%",
        lambda x: x >= 0.999,
        ("stochastic",),
        "barricades passed / on the road (met + never reached) on gen314, all layouts and "
        "seeds, both driving modes",
    ),
    Claim(
        "gen_stochastic_better",
        "The stochastic-reward agent generalizes better than the deterministic-reward one.",
        "qualitative (Video 2)",
        "generalization.png",
        difference(
            barricade_share("stochastic"),
            barricade_share("deterministic"),
        ),
        "%",
        lambda x: x > 0,
        ("deterministic", "stochastic"),
        "paired per seed: share of barricades passed, stochastic minus deterministic reward",
    ),
    Claim(
        "gen_high_curvature",
        "The agent failed to avoid obstacles placed in road sections with high curvature.",
        "qualitative (Video 3)",
        "collisions_curvature.png",
        curvature_gap(),
        "1/m",
        lambda x: x > 0,
        ("stochastic",),
        "median |curvature| at the barricades hit minus at those passed; > 0 supports",
    ),
    Claim(
        "turing_40pct",
        "A visual Turing test: the audience identified the human driver about 40 % of the time.",
        "≈ 40 % correct (ICR 2019 audience)",
        None,
        None,
        "%",
        note="not measured by `drivelab reproduce`: the blind voting study (README, Turing "
        "test) collects votes from people",
    ),
)


def evaluate_claims(r: StudyResults, command: str, skipped: dict[str, str]) -> list[dict[str, Any]]:
    """The report.json claims: {id, paper_claim, paper_value, our_value, interval, command,
    figure} + unit, per_seed, supports, note, status."""
    out = []
    for c in CLAIMS:
        row: dict[str, Any] = {
            "id": c.id,
            "paper_claim": c.paper_claim,
            "paper_value": c.paper_value,
            "our_value": None,
            "interval": None,
            "command": command,
            "figure": c.figure,
            "unit": c.unit,
            "per_seed": {},
            "supports": None,
            "shown": None,
            "note": c.note,
        }
        reasons = [f"{g}: {skipped[g]}" for g in c.needs if g in skipped]
        if c.per_seed is None:
            row["status"] = "not measured"
            row["command"] = None
        elif reasons:
            row["status"] = "not run: " + "; ".join(reasons)
        else:
            values = c.per_seed(r)
            iv = seed_interval(list(values.values()))
            row["per_seed"] = {str(k): v for k, v in values.items()}
            if iv is None:
                row["status"] = (
                    "no value: no drive reached what the measure needs (a barricade; two "
                    "completed rounds for a GP or a variance ratio), or its drives failed "
                    "(see errors)"
                )
            else:
                row["our_value"] = iv["mean"]
                row["interval"] = iv
                row["supports"] = bool(c.supports(iv["mean"])) if c.supports else None
                row["shown"] = shown(c.supports, iv)
                row["status"] = "measured"
                row["text"] = fmt_interval(iv, c.unit, 3 if c.unit == "1/m" else 2)
        out.append(row)
    return out


def shown(test: Callable[[float], bool] | None, iv: dict[str, Any]) -> bool | None:
    """Whether the seeds settle it: True when the whole t interval agrees with the claim,
    False when the whole interval disagrees, None when it spans both or there is no interval
    (one seed). `supports` reads the mean alone."""
    if test is None or iv.get("low") is None or iv.get("high") is None:
        return None
    # The whole interval, not its ends: a claim such as |x| < 2 can hold inside an
    # interval whose two ends both fail it.
    verdicts = {bool(test(float(x))) for x in np.linspace(iv["low"], iv["high"], SHOWN_GRID)}
    return verdicts.pop() if len(verdicts) == 1 else None


def group_of(e: EvalOutcome) -> str:
    return e.training.rsplit("-s", 1)[0]
