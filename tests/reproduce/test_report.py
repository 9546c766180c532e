"""Claims, intervals, figures and the report files, from a made-up study (no driving)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from tests.reproduce.fakes import fake_results
from workers.reproduce import figures, report
from workers.reproduce.claims import evaluate_claims
from workers.reproduce.estimate import estimate
from workers.reproduce.plan import build_plan
from workers.reproduce.profiles import PAPER
from workers.reproduce.report import skipped_groups, write_report
from workers.reproduce.results import StudyResults
from workers.reproduce.stats import seed_interval

REQUIRED = {"id", "paper_claim", "paper_value", "our_value", "interval", "command", "figure"}


def test_seed_interval_is_students_t() -> None:
    iv = seed_interval([1.0, 2.0, 3.0])
    assert iv is not None and iv["n"] == 3 and iv["mean"] == pytest.approx(2.0)
    # t(0.975, 2) = 4.3027; sd = 1; half = 4.3027 / sqrt(3)
    assert iv["high"] - iv["mean"] == pytest.approx(4.302653 / math.sqrt(3), rel=1e-5)
    one = seed_interval([5.0, None, float("nan")])
    assert one is not None and one["n"] == 1 and one["low"] is None
    assert seed_interval([]) is None


def test_claims_are_computed_per_seed() -> None:
    r = fake_results(seeds=(1, 2))
    claims = {c["id"]: c for c in evaluate_claims(r, "drivelab reproduce", skipped_groups(r))}
    bias = claims["det_speed_overestimate"]
    assert bias["status"] == "measured"
    assert bias["per_seed"] == {"1": 6.5, "2": 7.0}
    assert bias["our_value"] == pytest.approx(6.75) and bias["interval"]["n"] == 2
    assert bias["supports"] is True
    # The stochastic agent's variance ratio (0.9) is closer to 1 than the deterministic (0.05).
    assert claims["stoch_variability_D"]["our_value"] < 0
    assert claims["stoch_variability_D"]["supports"] is True
    # Generalization: the stochastic agent hit one barricade of 8 met per drive, and never
    # reached 2 more: it passed 7 of the road's 10.
    assert claims["gen_stochastic_avoids_all"]["our_value"] == pytest.approx(7 / 10)
    assert claims["gen_stochastic_avoids_all"]["supports"] is False
    assert claims["gen_high_curvature"]["our_value"] == pytest.approx(0.02 - 0.002)
    # The FOV variant was not run: the claim says why, with no number.
    fov = claims["fov_speed_bias"]
    assert fov["our_value"] is None and fov["status"].startswith("not run")
    assert claims["turing_40pct"]["status"] == "not measured"


def test_a_claim_is_shown_only_when_its_whole_interval_agrees() -> None:
    from workers.reproduce.claims import shown

    below = lambda x: x < 0  # noqa: E731
    assert shown(below, seed_interval([-3.0, -2.0, -2.5])) is True
    assert shown(below, seed_interval([1.0, 2.0, 1.5])) is False
    assert shown(below, seed_interval([-40.0, 2.0, -1.0])) is None  # spans 0
    assert shown(below, seed_interval([-1.0])) is None  # one seed: no interval
    assert shown(None, seed_interval([-3.0, -2.0])) is None
    # A claim of a band (|x| < 2): both ends outside it, the middle inside, is not settled.
    similar = lambda x: abs(x) < 2.0  # noqa: E731
    assert shown(similar, seed_interval([1.5, 3.4])) is None  # +2.44 [-9.33, +14.21]
    assert shown(similar, seed_interval([0.5, 1.0, 0.7])) is True
    assert shown(similar, seed_interval([5.0, 6.0, 7.0])) is False
    r = fake_results(seeds=(1, 2))
    claims = {c["id"]: c for c in evaluate_claims(r, "x", skipped_groups(r))}
    assert all("shown" in c for c in claims.values())


def test_near_zero_variance_ratios_read_as_the_cap() -> None:
    from workers.reproduce.claims import LOG_DISTANCE_CAP, _log_distance

    # A deterministic policy's ratio is 0 or float noise: both read as the cap, so the
    # difference between two agents is not set by that noise.
    assert _log_distance(0.0) == _log_distance(1e-30) == LOG_DISTANCE_CAP
    assert _log_distance(0.25) == pytest.approx(2.0) and _log_distance(4.0) == pytest.approx(2.0)
    assert _log_distance(1.0) == 0.0


def test_the_fov_claim_pairs_seeds() -> None:
    r = fake_results(seeds=(1, 2), with_fov=True)
    claims = {c["id"]: c for c in evaluate_claims(r, "x", skipped_groups(r))}
    assert claims["fov_speed_bias"]["per_seed"] == {"1": pytest.approx(-3.0)}
    # The look-ahead agent of the fakes is as fast as the 300 m one: a difference of 0.
    assert claims["fov_lookahead_speed_bias"]["per_seed"] == {"1": pytest.approx(0.0)}


def fake_figures(results, folder: Path, rows) -> dict:
    """Stands in for the drawing (seconds per figure on a loaded machine): test_figures."""
    names = {"fig7": "fig7_deterministic_agent.png", "fig10": "fig10_stochastic_vs_expert.png"}
    for name in names.values():
        (folder / name).write_bytes(b"\x89PNG fake")
    return {**dict.fromkeys(figures.PAPER_KEYS), **names}


def test_report_files(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(report, "all_figures", fake_figures)
    r = fake_results(seeds=(1, 2))
    est = estimate(r, build_plan(PAPER))
    doc = write_report(r, tmp_path, "drivelab reproduce --profile quick --out X", est)
    html = (tmp_path / "report.html").read_text()
    data = json.loads((tmp_path / "report.json").read_text())
    assert data == doc
    assert all(set(c) >= REQUIRED for c in data["claims"])
    assert data["synthetic"] is True and "Synthetic data" in html
    assert "src='fig7_deterministic_agent.png'" in html
    assert "Fig 7 (paper)" in html and "not available as an image" in html
    assert "not drawn" in html  # a figure without its data says so
    assert data["estimate"]["label"].startswith("estimate")
    assert data["estimate"]["total_s"] > 0
    assert "fov-long" in data["skipped"]
    main = {(row["variant"], row["mode"]): row for row in data["tables"]["main"]}
    assert main[("deterministic", "deterministic")]["speed_bias_kmh"]["n"] == 2
    md = (tmp_path / "report.md").read_text()
    assert "Synthetic data" in md and "drivelab reproduce --profile quick --out X" in md
    for c in data["claims"]:  # every claim is a row, with its number or why there is none
        row = next(line for line in md.splitlines() if line.startswith(f"| `{c['id']}`"))
        assert (c["text"] if c["status"] == "measured" else c["status"]) in row
    bias = main[("deterministic", "deterministic")]["speed_bias_kmh"]
    det_row = next(line for line in md.splitlines() if line.startswith("| deterministic | det"))
    assert f"{bias['mean']:+.2f} km/h" in det_row
    assert "`fov-long`:" in md  # not run, and why
    gen = next(line for line in md.splitlines() if line.startswith("| stochastic | det")
               and "%)" in line)  # fmt: skip
    assert "(87.5 %)" in gen and "(70.0 %)" in gen  # of those met, of the road's
    assert "passed / on the road" in html
    gen_rows = {(g["variant"], g["mode"], g["layout"]): g for g in data["tables"]["generalization"]}
    det = next(g for (v, _, _), g in gen_rows.items() if v == "deterministic")
    assert det["left_road"] == det["drives"] and det["left_road_curvature_1pm"] == 0.02
    sto = next(g for (v, _, _), g in gen_rows.items() if v == "stochastic")
    assert sto["left_road"] == 0 and sto["left_road_curvature_1pm"] is None
    assert f"| {det['drives']} (0.0200 1/m) |" in md


def test_figures_of_the_paper(tmp_path: Path) -> None:
    r = fake_results(seeds=(1,))
    name = figures.comparison_figure(r, "stochastic", "stochastic", tmp_path, "f10.png", "Fig 10")
    assert name == "f10.png" and (tmp_path / name).stat().st_size > 10_000
    assert figures.curvature_figure(r, tmp_path) == "collisions_curvature.png"
    # No FOV variant and no trace of it: the figure still shows the 300 m agent.
    assert figures.agent_figure(r, "fov-long", "deterministic", tmp_path, "x.png", "x") is None


@pytest.mark.slow
def test_every_figure(tmp_path: Path) -> None:
    r = fake_results(seeds=(1, 2), with_fov=True)
    drawn = figures.all_figures(r, tmp_path, [])
    for key in figures.PAPER_KEYS:
        if key != "ablations":
            assert drawn[key] and (tmp_path / drawn[key]).stat().st_size > 10_000, key


def test_results_round_trip(tmp_path: Path) -> None:
    r = fake_results(seeds=(1,))
    r.save(tmp_path)
    back = StudyResults.load(tmp_path)
    assert back.trainings.keys() == r.trainings.keys()
    assert len(back.evaluations) == len(r.evaluations)
    e0, b0 = r.evaluations[0], back.evaluations[0]
    assert b0.trace is not None and e0.trace is not None
    assert b0.trace["D"].shape == e0.trace["D"].shape
    assert back.human_band is not None
