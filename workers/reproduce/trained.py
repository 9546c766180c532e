"""Trainings made elsewhere, given to a study: `drivelab reproduce --trained ID=CHECKPOINT`.

A study's trainings are its most expensive stage (days for the `paper` profile on 2 cores).
The training benchmark (`python -m workers.rl.bench`) trains with a wall-clock budget,
stages and a validated best checkpoint, which a profile's fixed step count does not
express; its checkpoints can stand in for a study's trainings, so that the study evaluates
exactly the agents that the benchmark measured. A given checkpoint must be what the
training it replaces would have been: the same reward mode, policy and seed (and the group's
further options), else the study would compare the wrong agents under the right names.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from workers.errors import UserError
from workers.reproduce.plan import Plan
from workers.reproduce.results import TrainingOutcome


def parse_trained(items: list[str] | None) -> dict[str, Path]:
    """`ID=PATH` strings -> {training id: checkpoint path}."""
    out: dict[str, Path] = {}
    for item in items or []:
        tid, sep, path = item.partition("=")
        if not sep or not tid.strip() or not path.strip():
            raise UserError(
                f"--trained {item!r}: write ID=CHECKPOINT, e.g. "
                "--trained stochastic-s1=out/bench/agent.pt"
            )
        tid = tid.strip()
        if tid in out:
            raise UserError(f"--trained names {tid} twice; give each training once")
        out[tid] = Path(path.strip())
    return out


def _expected(plan: Plan, tid: str) -> dict[str, Any]:
    """What the checkpoint must share with the training it replaces: the group's settings,
    the seed and the networks' shape (not the step count: that is how it was trained)."""
    spec = plan.training(tid)
    return {"hidden_sizes": list(plan.profile.hidden_sizes), **spec.overrides}


def _mismatches(config: dict[str, Any], expected: dict[str, Any]) -> list[str]:
    out = []
    for key, want in expected.items():
        if key == "reward":
            have_mode = (config.get("reward") or {}).get("mode")
            if have_mode != want["mode"]:
                out.append(f"reward mode {have_mode!r}, the study needs {want['mode']!r}")
            continue
        have = config.get(key)
        if isinstance(want, (list, tuple)):
            have = list(have) if isinstance(have, (list, tuple)) else have
            want = list(want)
        if have != want:
            out.append(f"{key} {have!r}, the study needs {want!r}")
    return out


def given_trainings(plan: Plan, given: dict[str, Path]) -> dict[str, TrainingOutcome]:
    """Check each given checkpoint against the training it replaces; their outcomes."""
    from workers.rl.checkpoint import load_checkpoint

    runnable = {t.id for t in plan.runnable_trainings()}
    out: dict[str, TrainingOutcome] = {}
    for tid, path in given.items():
        if tid not in runnable:
            raise UserError(
                f"--trained {tid}: the {plan.profile.name} profile has no such training; "
                f"choose from {', '.join(sorted(runnable))}"
            )
        state = load_checkpoint(path)  # a UserError naming the path if it is not one
        bad = _mismatches(state.get("config", {}), _expected(plan, tid))
        if bad:
            raise UserError(
                f"--trained {tid}={path}: the checkpoint has {'; '.join(bad)}. Give the "
                "checkpoint of a training with those settings"
            )
        meta = state.get("meta") or {}
        source = f"given: {path}"
        if meta.get("command"):
            source += f", trained by `{meta['command']}`"
        if meta.get("commit"):
            source += f" at commit {str(meta['commit'])[:7]}"
        out[tid] = TrainingOutcome(
            tid,
            str(path),
            int(state.get("global_step", 0)),
            float(state.get("elapsed_s", 0.0)),
            source=source,
        )
    return out
