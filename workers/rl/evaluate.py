"""Evaluate a trained agent: drive N rounds, compare its D(s), V(s) with the expert's band.

The human-likeness measures follow the paper's Results and DESIGN.md: the fraction of the
agent's points inside the expert's 99 % band (mean ± 2.576 σ of the human GP at the same
station), the mean speed gap (the paper found its agent too fast), collisions and the
completed rounds. When `workers.gp` can fit the agent, the GP-to-GP comparison is added.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch

from workers.rewards.reference import Z_99
from workers.rl import mixture
from workers.rl.networks import MDNActorCritic

Mode = Literal["deterministic", "stochastic"]
DEFAULT_ROUNDS = 7  # the paper drove seven rounds after training
TRACE_KEYS = ("s", "station_in_lap", "D", "V", "steering", "torque", "x", "y", "heading")


@dataclass
class EvalResult:
    rounds_completed: int
    collisions: int
    end_reasons: dict[str, int]
    steps: int
    D_in_band: float
    V_in_band: float
    speed_bias_kmh: float
    D_mae_m: float
    V_mae_kmh: float
    trace: dict[str, np.ndarray] = field(repr=False)  # every step, all attempts concatenated
    attempt: np.ndarray = field(repr=False)  # attempt index of each step
    gp_comparison: dict[str, float] | None = None

    def summary(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "rounds_completed": self.rounds_completed,
            "collisions": self.collisions,
            "D_in_band": self.D_in_band,
            "V_in_band": self.V_in_band,
            "speed_bias_kmh": self.speed_bias_kmh,
            "D_mae_m": self.D_mae_m,
            "V_mae_kmh": self.V_mae_kmh,
            "end_reasons": self.end_reasons,
            "steps": self.steps,
        }
        if self.gp_comparison is not None:
            out["gp_comparison"] = self.gp_comparison
        return out


def policy_action(
    policy: MDNActorCritic, obs: np.ndarray, mode: Mode, generator: torch.Generator
) -> np.ndarray:
    """Clipped env actions (n, 2). Deterministic: the mean of the most probable component."""
    with torch.no_grad():
        params = policy.mixture(torch.from_numpy(np.asarray(obs, dtype=np.float32)))
        if mode == "deterministic":
            a = mixture.mode_action(params)
        else:
            a = mixture.sample(params, generator)
    return np.clip(a.numpy(), -1.0, 1.0)


def band_measures(
    station_in_lap: np.ndarray, d: np.ndarray, v: np.ndarray, band: dict[str, Any]
) -> dict[str, float]:
    """The agent's points against the human band at the same stations."""
    from workers.rewards.reference import HumanReference

    if len(station_in_lap) == 0:
        nan = float("nan")
        return {"D_in_band": 0.0, "V_in_band": 0.0, "speed_bias_kmh": nan, "D_mae_m": nan,
                "V_mae_kmh": nan}  # fmt: skip
    ref = HumanReference(
        grid_step_m=float(band["grid_step_m"]),
        track_length_m=float(band["track_length_m"]),
        D_mean=np.asarray(band["D_mean"], np.float64),
        D_std=np.asarray(band["D_std"], np.float64),
        V_mean=np.asarray(band["V_mean"], np.float64),
        V_std=np.asarray(band["V_std"], np.float64),
        D_samples=np.zeros((0, 0)),
        V_samples=np.zeros((0, 0)),
    )
    at = ref.band_at(station_in_lap)
    return {
        "D_in_band": float(np.mean(np.abs(d - at["D_mean"]) <= Z_99 * at["D_std"])),
        "V_in_band": float(np.mean(np.abs(v - at["V_mean"]) <= Z_99 * at["V_std"])),
        "speed_bias_kmh": float(np.mean(v - at["V_mean"])),
        "D_mae_m": float(np.mean(np.abs(d - at["D_mean"]))),
        "V_mae_kmh": float(np.mean(np.abs(v - at["V_mean"]))),
    }


def drive(
    policy: MDNActorCritic,
    env: Any,
    rounds: int,
    mode: Mode = "deterministic",
    seed: int = 0,
    max_attempts: int | None = None,
    start: dict[str, float] | None = None,
) -> tuple[dict[str, np.ndarray], np.ndarray, dict[str, int], int]:
    """Drive one car until `rounds` rounds are done; a crash ends that attempt and the next
    one starts again from the start (at most `max_attempts`, default `rounds`).

    `env` is a one-car BatchedDrivingEnv with max_rounds >= rounds and autoreset disabled.
    Returns the per-step trace, the attempt index of each step, end reasons, rounds done.
    """
    gen = torch.Generator().manual_seed(seed)
    attempts = max_attempts or rounds
    trace: dict[str, list[np.ndarray]] = {k: [] for k in TRACE_KEYS}
    attempt_of: list[int] = []
    reasons: dict[str, int] = {}
    done_rounds = 0
    for k in range(attempts):
        if done_rounds >= rounds:
            break
        opts = {"reset_mask": np.ones(1, dtype=bool), **(start or {})}
        obs, _ = env.reset(seed=seed + k, options=opts)
        while True:
            obs, _, term, trunc, info = env.step(policy_action(policy, obs, mode, gen))
            rc = int(np.asarray(info["rounds_completed"])[0])
            if done_rounds + rc < rounds or bool(term[0]):
                # The step that completes the last round lands just past the start line:
                # it belongs to no driven round, so it is not recorded.
                for key in TRACE_KEYS:
                    trace[key].append(np.asarray(info[key], dtype=np.float64)[:1])
                attempt_of.append(k)
            if bool(term[0]) or bool(trunc[0]) or done_rounds + rc >= rounds:
                reason = str(np.asarray(info["end_reason"], dtype=object)[0]) or "rounds_completed"
                reasons[reason] = reasons.get(reason, 0) + 1
                done_rounds += rc
                break
    out = {k: np.concatenate(v) if v else np.zeros(0) for k, v in trace.items()}
    return out, np.asarray(attempt_of, dtype=np.int64), reasons, done_rounds


def evaluate_policy(
    policy: MDNActorCritic,
    env: Any,
    band: dict[str, Any],
    rounds: int = DEFAULT_ROUNDS,
    mode: Mode = "deterministic",
    seed: int = 0,
    fit_gp: bool = True,
) -> EvalResult:
    policy.eval()
    trace, attempt, reasons, done = drive(policy, env, rounds, mode, seed)
    m = band_measures(trace["station_in_lap"], trace["D"], trace["V"], band)
    # A GP of the agent is only comparable along the whole lap when it drove whole rounds
    # (a fit extrapolates over stations it never reached); a fit needs two rounds.
    comparison = None
    if fit_gp and done >= 2:
        comparison = agent_gp_comparison(trace, attempt, band)
    return EvalResult(
        rounds_completed=done,
        collisions=reasons.get("collision", 0),
        end_reasons=reasons,
        steps=len(trace["s"]),
        trace=trace,
        attempt=attempt,
        gp_comparison=comparison,
        **m,
    )


def round_ids(trace: dict[str, np.ndarray], attempt: np.ndarray) -> np.ndarray:
    """One id per driven round: a new round starts where the station wraps or a new
    attempt begins."""
    s = trace["station_in_lap"]
    new = np.ones(len(s), dtype=bool)
    new[1:] = (np.diff(s) < -0.5 * float(np.max(s, initial=1.0))) | (np.diff(attempt) != 0)
    return np.cumsum(new) - 1


def agent_gp_comparison(
    trace: dict[str, np.ndarray], attempt: np.ndarray, band: dict[str, Any]
) -> dict[str, float] | None:
    """Fit the agent's DriverGP and compare it with the human's (workers.gp `compare`).

    Needs the human GP in the band (checkpoints of `drivelab train` hold it) and at least
    two rounds of agent driving (a GP fit needs two); otherwise None.
    """
    blob = band.get("human_gp")
    ids = round_ids(trace, attempt)
    if blob is None or np.unique(ids).size < 2:
        return None
    from workers.gp.driver import DriverGP
    from workers.gp.similarity import compare

    human = DriverGP.from_bytes(blob)
    agent = DriverGP(human.track_length_m).fit_arrays(
        trace["station_in_lap"], trace["D"], trace["V"], ids
    )
    result = compare(human, agent)
    out: dict[str, float] = {}
    for name, var in result.variables.items():
        for key in ("fraction_inside", "mean_abs_dmean", "mean_kl", "mean_w2", "band_iou"):
            out[f"{name}_{key}"] = float(getattr(var, key))
    return out


def evaluate_checkpoint(
    checkpoint: str | Path,
    rounds: int = DEFAULT_ROUNDS,
    mode: Mode = "deterministic",
    seed: int = 0,
    png: str | Path | None = None,
    fit_gp: bool = True,
) -> EvalResult:
    """Load a checkpoint, drive its track `rounds` rounds, measure, optionally draw a PNG."""
    from workers.rl.checkpoint import load_policy

    if rounds < 1:
        raise ValueError("rounds must be at least 1, e.g. --rounds 7")
    if mode not in ("deterministic", "stochastic"):
        raise ValueError("mode must be 'deterministic' or 'stochastic'")
    policy, config, state = load_policy(checkpoint)
    band = state.get("human_band") or {}
    if not band:
        raise ValueError(
            f"{checkpoint} holds no human band; evaluate a checkpoint written by drivelab train"
        )
    import workers.sim as sim

    env = sim.BatchedDrivingEnv(
        1, track=config.track, layout=config.layout, layout_seed=config.layout_seed,
        max_rounds=rounds, autoreset_mode="disabled",
    )  # fmt: skip
    result = evaluate_policy(policy, env, band, rounds, mode, seed, fit_gp)
    if png is not None:
        from workers.rl.plots import comparison_png

        comparison_png(result, band, png, title=f"{Path(checkpoint).name} ({mode})")
    return result
