"""Calibrating a stochastic policy's sampling noise to the expert's control texture.

A deterministic agent's steering and throttle are smoother than the expert's (whose hands
and foot tremble); sampled with the learned spread its throttle moves twice as much from
one 0.1 s step to the next as the expert's (README, "The band term"). Both give the agent
away to the judge. Here the sampling spread of each control is scaled so that its mean
|change| per step matches the expert's **fit session**, the training data, never the
held-out session that judges it:

- the agent drives `rounds` rounds stochastically at each factor of `GRID` (both controls
  scaled alike), with a calibration seed that no evaluation uses;
- per control, the factor where the agent's mean |Δ| crosses the expert's is read off the
  grid by linear interpolation (clipped to the grid's ends, since |Δ| rises with the factor).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

CONTROLS = ("steering", "torque")
GRID = (0.25, 0.5, 0.75, 1.0, 1.5)
CALIBRATION_SEED = 9_000  # no evaluation drives with it (they use 0, 1, 2, ... and 1000)


def factor_for(grid: tuple[float, ...], steps: list[float], target: float) -> float:
    """The factor where `steps` (the mean |Δ| at each grid factor, rising) reaches `target`,
    linearly interpolated; the grid's end when the target lies beyond it."""
    order = np.argsort(steps)
    return float(np.interp(target, np.asarray(steps)[order], np.asarray(grid)[order]))


def calibrate(
    checkpoint: Path, expert_fit: Any, rounds: int, grid: tuple[float, ...] = GRID
) -> dict[str, Any]:
    """{"std_scale": (steering, torque), "target": the expert's mean |Δ| per control,
    "grid": [{"factor", "steering", "torque"}, ...]} for `checkpoint` against `expert_fit`
    (a DriverRun with the controls)."""
    from workers.pipeline.evaluation import evaluate_checkpoint
    from workers.pipeline.judge_channels import mean_abs_step
    from workers.pipeline.references import run_from_trace

    target = mean_abs_step(expert_fit)
    rows = []
    for factor in grid:
        r = evaluate_checkpoint(checkpoint, rounds, "stochastic", CALIBRATION_SEED,
                                fit_gp=False, std_scale=factor).result  # fmt: skip
        run = run_from_trace(r.trace, r.attempt, "agent", r.collisions, r.rounds_completed)
        steps = mean_abs_step(run)
        rows.append({"factor": factor, **{c: steps[c] for c in CONTROLS}})
    scale = tuple(
        factor_for(grid, [row[c] for row in rows], float(target[c]))  # type: ignore[arg-type]
        for c in CONTROLS
    )
    return {"std_scale": scale, "target": {c: target[c] for c in CONTROLS}, "grid": rows}
