"""D-in-band split by road section (`workers.gp.band_misses`): known answers on a made-up
band, and the CLI's rows against the scorecard's measure."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from workers.gp.band_misses import SECTIONS, band_misses, sections
from workers.pipeline import band_misses as cli
from workers.pipeline.evaluation import band_measures
from workers.pipeline.references import DriverRun

LAP_M = 1000.0


def _band() -> dict[str, object]:
    """A 1 km lap on a 1 m grid: the right lane (D +3 m, σ 0.12 m) for 0-400 m, a lane change
    (σ 1 m) to 500 m, the left lane (−3 m, σ 0.15 m) to 900 m, a change back."""
    s = np.arange(0.0, LAP_M)
    mean = np.select([s < 400, s < 500, s < 900], [3.0, 3.0 - 6.0 * (s - 400) / 100, -3.0],
                     -3.0 + 6.0 * (s - 900) / 100)  # fmt: skip
    std = np.select([s < 400, s < 500, s < 900], [0.12, 1.0, 0.15], 1.0)
    return {"grid_step_m": 1.0, "track_length_m": LAP_M, "D_mean": mean, "D_std": std,
            "V_mean": np.full(s.size, 80.0), "V_std": np.full(s.size, 3.0)}  # fmt: skip


def _rows(d: np.ndarray) -> dict[str, dict]:
    b = _band()
    return {r.section: r.to_dict() for r in band_misses(d, b["D_mean"], b["D_std"])}


def test_the_sections_come_from_the_experts_band() -> None:
    b = _band()
    kind = sections(b["D_mean"], b["D_std"])
    assert (kind[:400] == "settled right lane").all()
    assert (kind[500:900] == "settled left lane").all()
    assert (kind[400:500] == "lane change").all() and (kind[900:] == "lane change").all()


def test_an_offset_held_in_the_right_lane_is_found_there_and_only_there() -> None:
    b = _band()
    d = np.array(b["D_mean"], dtype=np.float64)
    d[:400] -= 0.5  # 0.5 m left of the expert in the right lane: outside its ±0.31 m
    rows = _rows(d)
    assert list(rows) == list(SECTIONS)
    right, left, change, every = (rows[n] for n in SECTIONS)
    assert right["share"] == pytest.approx(0.4) and right["out_of_band"] == 1.0
    assert right["mean_dev_m"] == pytest.approx(-0.5) and right["std_dev_m"] == pytest.approx(0.0)
    assert right["band_std_m"] == pytest.approx(0.12) and right["share_of_misses"] == 1.0
    assert left["out_of_band"] == 0.0 and change["out_of_band"] == 0.0
    assert sum(rows[n]["share"] for n in SECTIONS[:3]) == pytest.approx(1.0)
    assert every["out_of_band"] == pytest.approx(0.4) and every["points"] == 1000
    # The same points against the scorecard's measure: its D in band is 1 − all's misses.
    m = band_measures(np.arange(0.0, LAP_M), d, np.full(1000, 80.0), b)
    assert m["D_in_band"] == pytest.approx(1.0 - every["out_of_band"])


def test_weaving_shows_as_spread_not_offset_and_a_missing_section_is_none() -> None:
    b = _band()
    d = np.array(b["D_mean"], dtype=np.float64)
    d[500:900] += 0.4 * np.where(np.arange(400) % 2 == 0, 1.0, -1.0)  # ±0.4 m around it
    left = _rows(d)["settled left lane"]
    assert left["mean_dev_m"] == pytest.approx(0.0) and left["std_dev_m"] == pytest.approx(0.4)
    assert left["out_of_band"] == 1.0  # 0.4 m > 2.576 × 0.15 m
    short = band_misses(d[:300], b["D_mean"][:300], b["D_std"][:300])
    assert short[1].to_dict()["out_of_band"] is None and short[1].points == 0
    with pytest.raises(ValueError, match="must match"):
        band_misses(d[:10], b["D_mean"], b["D_std"])


def test_the_cli_measures_the_agent_and_the_references_against_one_band(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    b = _band()
    s = np.tile(np.arange(0.0, LAP_M), 2)
    on_mean = np.tile(np.asarray(b["D_mean"]), 2)
    zeros = np.zeros(s.size)
    trace = {"s": s + LAP_M * np.repeat([0.0, 1.0], 1000), "station_in_lap": s,
             "D": on_mean - 0.5, "V": np.full(s.size, 80.0), "steering": zeros,
             "torque": zeros}  # fmt: skip
    result = SimpleNamespace(trace=trace, attempt=np.zeros(s.size, int), band=b, collisions=0,
                             rounds_completed=2)  # fmt: skip
    ev = SimpleNamespace(result=result, track="paper", layout="paper17", layout_seed=None,
                         config=SimpleNamespace(expert_seed=0))  # fmt: skip
    expert = DriverRun("participant-1 (held-out session)", "expert-heldout", s,
                       np.repeat([0, 1], 1000), on_mean, np.full(s.size, 80.0))  # fmt: skip
    seen = {}

    def fake_reference_context(*args):
        seen["args"] = args
        return SimpleNamespace(reference_runs=[expert])

    monkeypatch.setattr("workers.pipeline.evaluation.evaluate_checkpoint",
                        lambda *a, **k: ev)  # fmt: skip
    monkeypatch.setattr("workers.pipeline.scorecard.reference_context", fake_reference_context)
    rows = cli.measure(tmp_path / "agent.pt", 2)
    assert [r["driver"] for r in rows] == ["agent (deterministic)", expert.driver]
    agent_all, expert_all = rows[0]["sections"][-1], rows[1]["sections"][-1]
    # 0.5 m off: outside the settled bands (80 % of the lap), inside the lane changes' ±2.6 m.
    assert agent_all["out_of_band"] == pytest.approx(0.8) and expert_all["out_of_band"] == 0.0
    assert seen["args"][:4] == ("paper", "paper17", None, 0)
    (tmp_path / "agent.pt").write_bytes(b"")
    assert cli.main([str(tmp_path / "agent.pt"), "--rounds", "2"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("| driver | kind | section |") and len(lines) == 2 + 8 + 1
    assert "| agent (deterministic) | agent | settled right lane | 40.0 % | 100.0 % |" in lines[2]
    with pytest.raises(SystemExit):
        cli.main([str(tmp_path / "missing.pt")])
    assert "no checkpoint at" in capsys.readouterr().err


AGENT = "agent (deterministic)"


CURRICULUM = "bench_curriculum_3seeds_2026-12-25"
BAND = "bench_band_3seeds_2026-12-25"


@pytest.mark.parametrize(
    ("label", "bench", "file", "driver"),
    [
        ("participant-1 (held-out session)", CURRICULUM, "shipped_agent",
         "participant-1 (held-out session)"),
        ("shipped `agent.pt` (deterministic reward)", CURRICULUM, "shipped_agent", AGENT),
        ("intent fine-tune of `agent.pt` (60 + 28 min)", CURRICULUM, "intent_finetune", AGENT),
        ("curriculum seed 3", CURRICULUM, "seed-3", AGENT),
        ("control seed 1 (no ramp)", CURRICULUM, "control-seed-1", AGENT),
        ("participant-2", CURRICULUM, "shipped_agent", "participant-2"),
        ("baseline", CURRICULUM, "shipped_agent", "baseline"),
        ("band seed 1", BAND, "seed-1", AGENT),
        ("band seed 2", BAND, "seed-2", AGENT),
        ("band seed 3", BAND, "seed-3", AGENT),
    ],
)  # fmt: skip
def test_the_readme_table_is_the_committed_runs(
    label: str, bench: str, file: str, driver: str
) -> None:
    import json

    repo = Path(__file__).resolve().parents[2]
    folder = repo / "workers/rl/pretrained" / bench / "band_misses"
    rows = json.loads((folder / f"{file}.json").read_text())["rows"]
    parts = {p["section"]: p for p in next(r for r in rows if r["driver"] == driver)["sections"]}

    def cell(p: dict) -> str:
        dev = f"{p['mean_dev_m']:+.2f}".replace("-", "−")
        return f"{100 * p['out_of_band']:.1f} % ({dev}, {p['std_dev_m']:.2f} m)"

    line = " | ".join([f"| {label}", f"{100 * (1 - parts['all']['out_of_band']):.1f} %",
                       *(cell(parts[s]) for s in SECTIONS[:3])]) + " |"  # fmt: skip
    assert line in (repo / "README.md").read_text(), line
