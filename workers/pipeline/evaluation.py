"""Evaluate an agent: drive N rounds on the one-car env, compare its D(s), V(s) with the human.

The human-likeness measures follow the paper's Results and DESIGN.md: the fraction of the
agent's points inside the expert's 99 % band (mean ± BAND_Z_99 σ of the human GP at the
same station), the mean speed gap (the paper found its agent too fast), collisions and the
completed rounds. With two or more driven rounds and the human GP at hand, the agent's own
DriverGP is fitted and compared with the human's along s (`workers.gp.similarity`).

Any road can be driven: on the checkpoint's own road (its track, layout and layout seed)
the band is the one the checkpoint carries; on any other the synthetic expert drives that
road and its band is used (`workers.pipeline.road_expert`, cached). Every barricade met is
recorded as passed or hit, with the road's local curvature and the agent's speed there
(`workers.pipeline.barricades`). With `random_starts` every attempt starts at a random
station of the right lane at the expert's mean speed there.
"""

from __future__ import annotations

import math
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
    # One row per barricade met in a round (`workers.pipeline.barricades.KEYS`).
    barricades: list[dict[str, Any]] = field(default_factory=list, repr=False)
    # One row per attempt: how and where it ended (`workers.pipeline.barricades.ATTEMPT_KEYS`);
    # None where the env has no layout.
    attempts: list[dict[str, Any]] | None = field(default=None, repr=False)
    attempt_ends: list[str] = field(default_factory=list, repr=False)  # per attempt
    attempt_starts: list[dict[str, float]] = field(default_factory=list, repr=False)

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
        from workers.pipeline.barricades import counts

        out.update(counts(self.barricades, self.attempts))
        out["barricades"] = self.barricades
        if self.attempts is not None:
            out["attempts"] = self.attempts
        if self.comparison is not None:
            out["gp_comparison"] = self.gp_comparison
        if self.scorecard is not None:
            out.update(self.scorecard_flat or {})
            out["scorecard"] = self.scorecard
        return out


def evaluation_env(
    track: str, layout: str, layout_seed: int | None, rounds: int,
    sensor_range_m: float | None = None, lookahead_features: bool = False,
    curvature_preview: bool = False, intent: Any | None = None, torque_lag_s: float = 0.0,
) -> Any:  # fmt: skip
    """The one-car env an evaluation drives: no reward, room for `rounds` rounds, and no
    autoreset (a crash ends an attempt; `workers.rl.evaluate.drive` starts the next).
    `sensor_range_m`: the field of view the policy learned with (default: the sim's);
    `lookahead_features`: whether its state had the road data past the sensor (7 values),
    `curvature_preview`: whether it had the curvature just ahead (6 values); `intent`: the
    `DrivingReward` whose paths an intent policy is told (`intent_reward`; 10 values);
    `torque_lag_s`: the pedal's lag between its torque command and the car
    (`workers.rl.pedal_lag`)."""
    import workers.sim as sim
    from workers.rl.pedal_lag import with_torque_lag

    extra = {} if sensor_range_m is None else {"sensor_range_m": float(sensor_range_m)}
    env = sim.BatchedDrivingEnv(
        1, track=track, layout=layout, layout_seed=layout_seed, max_rounds=rounds,
        autoreset_mode="disabled", lookahead_features=bool(lookahead_features),
        curvature_preview=bool(curvature_preview), reward_fn=intent, **extra,
    )  # fmt: skip
    env = with_torque_lag(env, torque_lag_s)
    if intent is None:
        return env
    from workers.rl.intent_env import IntentObservation

    return IntentObservation(env, intent)


# An intent policy is evaluated on paths it never trained on: drawn with another seed than
# the training's (expert_seed), a new one at every lap, as the expert's rounds differ.
EVAL_INTENT_SEED_OFFSET = 7919
EVAL_INTENT_PATHS = 20


def intent_reward(config: Any, band: dict[str, Any]) -> Any | None:
    """The stochastic `DrivingReward` (a new path each lap) whose paths an evaluation tells
    a policy trained with `intent_features`; None for any other policy. The paths are drawn
    from the expert's GP in `band` (the checkpoint's, or the road's expert); a training on a
    reference file without a GP (`reference_path`, e.g. tests) is told that file's paths."""
    if not getattr(config, "intent_features", False):
        return None
    from workers.rewards import DrivingReward, HumanReference, RewardConfig

    blob = band.get("human_gp")
    file = Path(str(getattr(config, "reference_path", None) or ""))
    if blob is not None:
        from workers.gp.driver import DriverGP

        gp = DriverGP.from_bytes(blob)
        seed = int(getattr(config, "expert_seed", 0)) + EVAL_INTENT_SEED_OFFSET
        reference = HumanReference.from_driver_gp(gp, float(gp.track_length_m),
                                                  EVAL_INTENT_PATHS, seed)  # fmt: skip
    elif file.is_file():
        reference = HumanReference.load(file)
    else:
        raise UserError(
            "a policy with intent_features is told a path of the expert's GP, and there is "
            "none here: evaluate it on its own road, with the human band on"
        )
    return DrivingReward(reference.paths("stochastic"),
                         RewardConfig(mode="stochastic", path_per_lap=True))  # fmt: skip


def policy_env(
    config: Any, band: dict[str, Any], track: str, layout: str, layout_seed: int | None,
    rounds: int,
) -> Any:  # fmt: skip
    """`evaluation_env` for a policy trained with `config`: the sensor, road features,
    intent features and pedal lag it learned with."""
    return evaluation_env(track, layout, layout_seed, rounds,
                          getattr(config, "sensor_range_m", None),
                          getattr(config, "lookahead_features", False),
                          getattr(config, "curvature_preview", False),
                          intent_reward(config, band),
                          getattr(config, "torque_lag_s", 0.0))  # fmt: skip


def band_at(band: dict[str, Any], station_in_lap: np.ndarray) -> dict[str, np.ndarray]:
    """The human band's `D_mean`, `D_std`, `V_mean`, `V_std` at the given stations."""
    from workers.rewards.reference import HumanReference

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
    return ref.band_at(station_in_lap)


def band_measures(
    station_in_lap: np.ndarray, d: np.ndarray, v: np.ndarray, band: dict[str, Any]
) -> dict[str, float]:
    """The agent's points against the human band at the same stations (NaN without a
    band or without points)."""
    from workers.gp.estimator import BAND_Z_99

    nan = float("nan")
    if "D_mean" not in band:
        return dict.fromkeys(("D_in_band", "V_in_band", "speed_bias_kmh", "D_mae_m", "V_mae_kmh"),
                             nan)  # fmt: skip
    if len(station_in_lap) == 0:
        return {"D_in_band": 0.0, "V_in_band": 0.0, "speed_bias_kmh": nan, "D_mae_m": nan,
                "V_mae_kmh": nan}  # fmt: skip
    at = band_at(band, station_in_lap)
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


RANDOM_START_SALT = 0x5EED  # random starts draw from (salt, reset seed): not the env's stream


def random_start(env: Any, band: dict[str, Any], seed: int) -> dict[str, float]:
    """A start at a random station of the right lane, `RANDOM_CLEARANCE_M` clear of its
    barricades, at the expert's mean speed there (a human-like speed), seeded. Without a
    band (`human_band=False`) the speed is drawn from U(30, 90) km/h as the env's own
    random start does."""
    from workers.sim.start import RANDOM_CLEARANCE_M, START_SPEED_RANGE_KMH
    from workers.sim.track import RIGHT_LANE_CENTER_M

    rng = np.random.default_rng((RANDOM_START_SALT, seed))
    length = float(env.track.length_m)
    lane = np.array([RIGHT_LANE_CENTER_M])
    station = np.array([rng.uniform(0.0, length)])
    for _ in range(1000):
        if env.core.clearance(station, lane)[0] >= RANDOM_CLEARANCE_M:
            break
        station = np.array([rng.uniform(0.0, length)])
    if "V_mean" in band:
        grid = np.arange(len(band["V_mean"])) * float(band["grid_step_m"])
        speed = float(np.interp(station[0], grid, np.asarray(band["V_mean"]), period=length))
    else:  # no human band asked for: the env's random start speed, U(30, 90) km/h
        speed = float(rng.uniform(*START_SPEED_RANGE_KMH))
    return {
        "station_m": float(station[0]),
        "track_position_m": float(RIGHT_LANE_CENTER_M),
        "speed_kmh": float(np.clip(speed, *START_SPEED_RANGE_KMH)),
    }


class _RecordingEnv:
    """The env as `drive` sees it, recording how each attempt starts and ends; with
    `band` given, every reset starts at a `random_start` seeded by the reset's seed."""

    def __init__(self, env: Any, band: dict[str, Any] | None) -> None:
        self.env, self.band = env, band
        self.starts: list[dict[str, float]] = []
        self.ends: list[str] = []

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        options = dict(options or {})
        if self.band is not None:
            options.update(random_start(self.env, self.band, int(seed or 0)))
        obs, info = self.env.reset(seed=seed, options=options)
        if all(k in info for k in ("s", "D", "V")):  # a one-car env of workers.sim
            self.starts.append({
                "station_m": float(np.asarray(info["s"])[0]),
                "track_position_m": float(np.asarray(info["D"])[0]),
                "speed_kmh": float(np.asarray(info["V"])[0]),
            })  # fmt: skip
        self.ends.append("")
        return obs, info

    def step(self, action: Any) -> Any:
        obs, reward, term, trunc, info = self.env.step(action)
        if bool(term[0]) or bool(trunc[0]):
            self.ends[-1] = str(np.asarray(info["end_reason"], dtype=object)[0])
        return obs, reward, term, trunc, info


def evaluate_policy(
    policy: Any,
    env: Any,
    band: dict[str, Any],
    rounds: int = EVAL_ROUNDS,
    mode: Mode = "deterministic",
    *,
    seed: int = 0,
    fit_gp: bool = True,
    random_starts: bool = False,
    std_scale: float | tuple[float, ...] = 1.0,
) -> EvalResult:
    """Drive `rounds` rounds with the policy (`workers.rl.evaluate.drive`) and measure.

    A GP of the agent is only comparable along the whole lap when it drove whole rounds
    (a fit extrapolates over stations it never reached), so it is fitted from two
    completed rounds on. `random_starts`: every attempt starts at a `random_start`.
    `std_scale`: stochastic driving with the policy's standard deviations times it.
    """
    from workers.pipeline.barricades import outcomes
    from workers.rl.evaluate import drive

    policy.eval()
    recorder = _RecordingEnv(env, band if random_starts else None)
    trace, attempt, reasons, done = drive(policy, recorder, rounds, mode, seed, std_scale=std_scale)
    # An attempt that stopped because the rounds were done ends as "rounds_completed".
    ends = [e or "rounds_completed" for e in recorder.ends]
    rows: list[dict[str, Any]] = []
    attempts: list[dict[str, Any]] | None = None
    layout = getattr(env, "layout", None)
    if layout is not None and hasattr(layout, "stations_m"):
        known = len(recorder.starts) == len(ends)
        starts = [s["station_m"] for s in recorder.starts] if known else None
        rows, attempts = outcomes(trace, attempt, ends, layout, starts_m=starts)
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
        barricades=rows,
        attempts=attempts,
        attempt_ends=ends,
        attempt_starts=recorder.starts,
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


def same_road(a: tuple[str, str, int | None], b: tuple[str, str, int | None]) -> bool:
    """Whether two (track, layout, layout seed) name the same road: an unseeded layout
    ignores the seed, a seeded one without a seed is seed 0 (`workers.sim.get_layout`)."""
    from workers.pipeline.road_expert import road_key

    return road_key(*a, 0) == road_key(*b, 0)


def expert_road(config: Any) -> tuple[str, str, int | None]:
    """The road the checkpoint's expert (its human band) drove: the training's track and
    layout; with a layout pool (`config.layout` not a layout) the paper's `paper17`."""
    from workers.sim.layouts import LAYOUTS

    layout = config.layout if config.layout in LAYOUTS else "paper17"
    return config.track, layout, config.layout_seed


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
    random_starts: bool = False,
    human_band: bool = True,
    std_scale: float | tuple[float, ...] = 1.0,
) -> CheckpointEvaluation:
    """Load a checkpoint and drive it `rounds` rounds on any road (default: the road its
    expert drove, `expert_road`).

    The band: on the checkpoint's own road the one it carries; on any other road the
    synthetic expert of that road (`workers.pipeline.road_expert`, driven once and cached
    under `cache_dir`/experts, about a minute the first time; `progress(fraction, text)` hears it).
    `random_starts`: every attempt starts at a random place (`random_start`).
    `human_band=False`: no band on another road (no expert driven; the band measures are
    NaN, collisions and barricades are counted as always).
    `std_scale`: stochastic driving (either mode's, with the scorecard) samples with the
    policy's standard deviations times it (1: as learned; a pair: steering's, torque's).
    `scorecard`: also drive the other mode and rank both among the reference drivers
    (`workers.pipeline.scorecard`; the references are driven once per track, layout and
    expert seed and cached under `cache_dir`, minutes the first time)."""
    import workers.sim as sim
    from workers.rl.checkpoint import load_policy

    if rounds < 1:
        raise UserError("rounds must be at least 1, e.g. --rounds 7")
    if mode not in MODES:
        raise UserError("mode must be 'deterministic' or 'stochastic'")
    factors = std_scale if isinstance(std_scale, tuple) else (std_scale,)
    if not all(f > 0 and math.isfinite(f) for f in factors) or len(factors) not in (1, 2):
        raise UserError(
            f"std_scale must be a positive number, or one per action (steering, torque); "
            f"1: as learned; not {std_scale}"
        )
    if track is not None:
        sim.get_track(track)  # an unknown name: one line naming the tracks
    if layout is not None and layout not in sim.LAYOUTS:
        raise UserError(f"unknown layout {layout!r}; choose one of: {', '.join(sim.LAYOUTS)}")
    policy, config, state = load_policy(checkpoint)
    own = expert_road(config)
    track = track or own[0]
    if layout is None:
        # On another track the checkpoint's layout is stretched to it (`paper17`) or
        # generated there (a seeded one), as `workers.sim.layouts` does for any track.
        layout = own[1]
        layout_seed = layout_seed if layout_seed is not None else own[2]
    place = (track, layout, layout_seed)
    band = state.get("human_band") or {}
    if not human_band and not same_road(place, own):
        if getattr(config, "intent_features", False):
            # Its paths are the road's expert's; a reference file is the training road's.
            raise UserError(
                "a policy with intent_features is told paths of the road's expert: evaluate "
                "it on another road with the human band on (drop --no-human-band)"
            )
        band = {"source": "none (human_band=False)"}
    elif same_road(place, own):
        if not band:
            raise UserError(
                f"{checkpoint} holds no human band; evaluate a checkpoint written by a training"
            )
        band = {**band, "source": "checkpoint"}
    else:
        from workers.pipeline.road_expert import road_band

        experts = Path(cache_dir) / "experts" if cache_dir is not None else None
        band = road_band(*place, expert_seed=int(getattr(config, "expert_seed", 0)),
                         chosen_on=own, cache_dir=experts, progress=progress)  # fmt: skip
    # The policy sees the world through the sensor (and the road features) it learned with.
    env = policy_env(config, band, track, layout, layout_seed, rounds)
    result = evaluate_policy(policy, env, band, rounds, mode, seed=seed, fit_gp=fit_gp,
                             random_starts=random_starts, std_scale=std_scale)  # fmt: skip
    if scorecard:
        from workers.pipeline.scorecard import evaluation_scorecard

        other = "stochastic" if mode == "deterministic" else "deterministic"
        second = evaluate_policy(policy, env, band, rounds, other, seed=seed, fit_gp=False,
                                 random_starts=random_starts, std_scale=std_scale)  # fmt: skip
        result.scorecard_flat, result.scorecard = evaluation_scorecard(
            [(f"agent ({mode})", result), (f"agent ({other})", second)],
            track, layout, layout_seed, expert_seed=config.expert_seed,
            rounds=EVAL_ROUNDS, cache_dir=cache_dir, progress=progress,
        )  # fmt: skip
    return CheckpointEvaluation(result, config, track, layout, layout_seed, mode, rounds)
