"""Calibrating the sampling spread to the expert's control texture (`workers.pipeline.texture`):
the interpolation, and a calibration on faked drives whose |Δ| grows with the factor."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from workers.pipeline import texture
from workers.pipeline.references import DriverRun


def test_the_factor_is_read_off_the_grid_and_clipped_to_its_ends() -> None:
    grid = (0.25, 0.5, 1.0)
    steps = [0.01, 0.02, 0.04]
    assert texture.factor_for(grid, steps, 0.03) == pytest.approx(0.75)
    assert texture.factor_for(grid, steps, 0.02) == pytest.approx(0.5)
    assert texture.factor_for(grid, steps, 0.001) == 0.25  # smoother than the smallest
    assert texture.factor_for(grid, steps, 0.5) == 1.0


def _run(steering_step: float, torque_step: float, n: int = 400) -> DriverRun:
    """Controls that alternate by ± the step: a mean |Δ| of 2 × step."""
    sign = np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    s = np.arange(n, dtype=np.float64)
    return DriverRun("driver", "agent", s, np.zeros(n, int), np.zeros(n), np.zeros(n),
                     steering=sign * steering_step, torque=0.3 + sign * torque_step)  # fmt: skip


def test_each_control_gets_the_factor_that_matches_the_expert(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Faked drives whose |Δ| is 0.01 × factor (steering) and 0.04 × factor (torque);
    the expert's are 0.012 and 0.02: the factors 1.2 and 0.5."""
    seen = []

    def evaluate_checkpoint(checkpoint, rounds, mode, seed, fit_gp=True, std_scale=1.0):
        seen.append((mode, seed, std_scale))
        return SimpleNamespace(
            result=SimpleNamespace(
                factor=std_scale, trace=None, attempt=None, collisions=0, rounds_completed=rounds
            )
        )

    def run_from_trace(trace, attempt, driver, collisions, rounds_completed):
        f = seen[-1][2]
        return _run(0.005 * f, 0.02 * f)

    monkeypatch.setattr("workers.pipeline.evaluation.evaluate_checkpoint", evaluate_checkpoint)
    monkeypatch.setattr("workers.pipeline.references.run_from_trace", run_from_trace)
    out = texture.calibrate(tmp_path / "agent.pt", _run(0.006, 0.01), rounds=7)
    assert [m for m, _, _ in seen] == ["stochastic"] * len(texture.GRID)
    assert {s for _, s, _ in seen} == {texture.CALIBRATION_SEED}
    assert out["std_scale"] == pytest.approx((1.2, 0.5))
    assert out["target"] == pytest.approx({"steering": 0.012, "torque": 0.02})
    assert [row["factor"] for row in out["grid"]] == list(texture.GRID)
