"""Evaluate an agent: drive N rounds on the one-car env, compare its D(s), V(s) with the human.

The human-likeness measures follow the paper's Results and DESIGN.md: the fraction of the
agent's points inside the expert's 99 % band (mean ± BAND_Z_99 σ of the human GP at the
same station), the mean speed gap (the paper found its agent too fast), collisions and the
completed rounds. With two or more driven rounds and the human GP at hand, the agent's own
DriverGP is fitted and compared with the human's along s (`workers.gp.similarity`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from workers.errors import UserError

if TYPE_CHECKING:
    from workers.gp.driver import DriverGP
    from workers.gp.similarity import SimilarityResult
    from workers.rl.evaluate import Mode

EVAL_ROUNDS = 7  # the paper drove seven rounds after training
MODES = ("deterministic", "stochastic")
GP_KEYS = ("fraction_inside", "mean_abs_dmean", "mean_kl", "mean_w2", "band_iou")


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
    agent_gp: DriverGP | None = field(default=None, repr=False)
    comparison: SimilarityResult | None = field(default=None, repr=False)
    band: dict[str, Any] = field(default_factory=dict, repr=False)  # the human band used
    # Filled by evaluate_checkpoint(..., scorecard=True) (workers.pipeline.scorecard): the
    # headline row's measures, flat, and every ranked row (agent and reference drivers).
    scorecard_flat: dict[str, Any] | None = field(default=None, repr=False)
    scorecard: list[dict[str, Any]] | None = field(default=None, repr=False)

    @property
    def gp_comparison(self) -> dict[str, float] | None:
        """The GP-to-GP summary, flat: `D_mean_kl`, `V_band_iou`, ..."""
        if self.comparison is None:
            return None
        return {
            f"{name}_{key}": float(getattr(var, key))
            for name, var in self.comparison.variables.items()
            for key in GP_KEYS
        }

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
        if self.comparison is not None:
            out["gp_comparison"] = self.gp_comparison
        if self.scorecard is not None:
            out.update(self.scorecard_flat or {})
            out["scorecard"] = self.scorecard
        return out


def evaluation_env(track: str, layout: str, layout_seed: int | None, rounds: int) -> Any:
    """The one-car env an evaluation drives: no reward, room for `rounds` rounds, and no
    autoreset (a crash ends an attempt; `workers.rl.evaluate.drive` starts the next)."""
    import workers.sim as sim

    return sim.BatchedDrivingEnv(
        1, track=track, layout=layout, layout_seed=layout_seed, max_rounds=rounds,
        autoreset_mode="disabled",
    )  # fmt: skip


def band_measures(
    station_in_lap: np.ndarray, d: np.ndarray, v: np.ndarray, band: dict[str, Any]
) -> dict[str, float]:
    """The agent's points against the human band at the same stations."""
    from workers.gp.estimator import BAND_Z_99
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
        "D_in_band": float(np.mean(np.abs(d - at["D_mean"]) <= BAND_Z_99 * at["D_std"])),
        "V_in_band": float(np.mean(np.abs(v - at["V_mean"]) <= BAND_Z_99 * at["V_std"])),
        "speed_bias_kmh": float(np.mean(v - at["V_mean"])),
        "D_mae_m": float(np.mean(np.abs(d - at["D_mean"]))),
        "V_mae_kmh": float(np.mean(np.abs(v - at["V_mean"]))),
    }


def compare_with_human(
    trace: dict[str, np.ndarray], attempt: np.ndarray, band: dict[str, Any]
) -> tuple[DriverGP | None, SimilarityResult | None]:
    """Fit the agent's DriverGP on its driven rounds and compare it with the human's.

    Needs the human GP in the band (checkpoints of a training hold it) and at least two
    rounds of agent driving (a GP fit needs two); otherwise (None, None).
    """
    from workers.rl.evaluate import round_ids

    blob = band.get("human_gp")
    if blob is None or len(trace.get("s", ())) == 0:
        return None, None
    ids = round_ids(trace, attempt)
    if np.unique(ids).size < 2:
        return None, None
    from workers.gp.driver import DriverGP
    from workers.gp.similarity import compare

    human = DriverGP.from_bytes(blob)
    agent = DriverGP(human.track_length_m).fit_arrays(
        trace["station_in_lap"], trace["D"], trace["V"], ids
    )
    return agent, compare(human, agent)


def evaluate_policy(
    policy: Any,
    env: Any,
    band: dict[str, Any],
    rounds: int = EVAL_ROUNDS,
    mode: Mode = "deterministic",
    seed: int = 0,
    fit_gp: bool = True,
) -> EvalResult:
    """Drive `rounds` rounds with the policy (`workers.rl.evaluate.drive`) and measure.

    A GP of the agent is only comparable along the whole lap when it drove whole rounds
    (a fit extrapolates over stations it never reached), so it is fitted from two
    completed rounds on.
    """
    from workers.rl.evaluate import drive

    policy.eval()
    trace, attempt, reasons, done = drive(policy, env, rounds, mode, seed)
    m = band_measures(trace["station_in_lap"], trace["D"], trace["V"], band)
    agent_gp, comparison = None, None
    if fit_gp and done >= 2:
        agent_gp, comparison = compare_with_human(trace, attempt, band)
    return EvalResult(
        rounds_completed=done,
        collisions=reasons.get("collision", 0),
        end_reasons=reasons,
        steps=len(trace["s"]),
        trace=trace,
        attempt=attempt,
        agent_gp=agent_gp,
        comparison=comparison,
        band=band,
        **m,
    )


@dataclass
class CheckpointEvaluation:
    """An evaluation of a checkpoint, with where it drove."""

    result: EvalResult
    config: Any  # the checkpoint's TrainConfig
    track: str
    layout: str
    layout_seed: int | None
    mode: str
    rounds: int


def evaluate_checkpoint(
    checkpoint: str | Path,
    rounds: int = EVAL_ROUNDS,
    mode: Mode = "deterministic",
    seed: int = 0,
    *,
    track: str | None = None,
    layout: str | None = None,
    layout_seed: int | None = None,
    fit_gp: bool = True,
    scorecard: bool = False,
    cache_dir: str | Path | None = None,
    progress: Any = None,
) -> CheckpointEvaluation:
    """Load a checkpoint and drive it `rounds` rounds on its track (another layout may be
    named), measured against the human band it carries.

    `scorecard`: also drive the other mode and rank both among the reference drivers
    (`workers.pipeline.scorecard`; the references are driven once per track, layout and
    expert seed and cached under `cache_dir`, minutes the first time)."""
    from workers.rl.checkpoint import load_policy

    if rounds < 1:
        raise UserError("rounds must be at least 1, e.g. --rounds 7")
    if mode not in MODES:
        raise UserError("mode must be 'deterministic' or 'stochastic'")
    policy, config, state = load_policy(checkpoint)
    band = state.get("human_band") or {}
    if not band:
        raise UserError(
            f"{checkpoint} holds no human band; evaluate a checkpoint written by a training"
        )
    if track is not None and track != config.track:
        raise UserError(
            f"{Path(checkpoint).name} learned on {config.track}; evaluating on {track} needs "
            "that track's human GP: evaluate on the checkpoint's track (other layouts are fine)"
        )
    layout = layout or config.layout
    layout_seed = layout_seed if layout_seed is not None else config.layout_seed
    env = evaluation_env(config.track, layout, layout_seed, rounds)
    result = evaluate_policy(policy, env, band, rounds, mode, seed, fit_gp)
    if scorecard:
        from workers.pipeline.scorecard import evaluation_scorecard

        other = "stochastic" if mode == "deterministic" else "deterministic"
        second = evaluate_policy(policy, env, band, rounds, other, seed, fit_gp=False)
        result.scorecard_flat, result.scorecard = evaluation_scorecard(
            [(f"agent ({mode})", result), (f"agent ({other})", second)],
            config.track, layout, layout_seed, expert_seed=config.expert_seed,
            rounds=EVAL_ROUNDS, cache_dir=cache_dir, progress=progress,
        )  # fmt: skip
    return CheckpointEvaluation(result, config, config.track, layout, layout_seed, mode, rounds)
