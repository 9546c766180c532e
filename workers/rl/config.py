"""Training configuration: the paper's hyperparameters (Appendix) as typed defaults."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from typing import Any, Literal

from workers.errors import UserError
from workers.rewards.config import RewardConfig
from workers.rl.rsi import RSI_SPEED_MODES
from workers.sim.core import DEFAULT_START_SPEED_KMH
from workers.sim.layouts import LAYOUTS
from workers.sim.sensor import MAX_SENSOR_RANGE_M, RANGE_M
from workers.sim.start import START_SPEED_RANGE_KMH
from workers.sim.tracks import TRACKS

PolicyKind = Literal["mdn", "gaussian"]
# Past a few seconds the throttle could not follow a barricade; a typo, not a pedal.
MAX_TORQUE_LAG_S = 5.0


@dataclass
class TrainConfig:
    """Everything a training run depends on; saved in every checkpoint.

    Paper values: γ 0.98, λ 0.95, clip 0.2, value coefficient 0.5, entropy coefficient 0.005,
    5 epochs, 3 Gaussians, dynamic batch size from B = 512, MB = 256 (Algorithm 1), reference
    state initialisation with speed ~ U(30, 90) km/h. Settled deviations (DESIGN.md): Adam
    step 3e-4 (the table's 1e-1 diverges), minibatch 256 (the table's 1024 is an option).

    Algorithm 1 with parallel cars: B counts the transitions of all cars together, each car
    contributes B / num_envs steps, and episodes continue across updates (the value of the
    last state is bootstrapped), so an episode longer than one rollout is not cut. The
    paper's single actor, which resets after every update, is `num_envs=1,
    reset_after_update=True` (update_on_completed_rounds is on by default). Every
    checkpoint_every_updates all cars start new episodes from a seeded reset: that is what
    makes a resumed run continue exactly as the uninterrupted one.

    reward_scale: the paper does not say how it scaled rewards; per-step rewards of up to
    ~100 (km/h) would give values of ~5,000, so the learner sees reward · 0.01 (logs and
    returns stay unscaled).
    """

    # run
    total_steps: int = 1_000_000  # env steps (transitions), summed over the parallel cars
    seed: int = 1  # seeds the policy, the optimiser, the starts and the sampling
    num_envs: int = 16  # parallel cars in one BatchedDrivingEnv (the paper used one actor)
    torch_threads: int = 1  # torch threads while simulating (README: "Training threads")
    update_threads: int = 1  # torch threads in the PPO update, while the simulator idles
    # Beside other work a second kernel thread waits for a busy core (README: "Speed").
    sim_threads: int = 1  # threads of the simulator's ray kernel (numba)
    # environment
    track: str = "paper"  # the road (workers.sim.TRACKS)
    layout: str = "paper17"  # the obstacle layout (workers.sim.LAYOUTS)
    layout_seed: int | None = None  # seed of a generated layout
    # per-episode road pool (README "Training for generalization"); None: the one road above
    layout_pool: list[str] | None = None  # layouts drawn anew each episode, e.g. paper17,gaussian
    track_pool: list[str] | None = None  # tracks drawn anew each episode, e.g. paper,gen314
    layout_bank_seeds: int = 4  # seeds per generated layout of the pool (1000, 1001, ...)
    layout_pool_weights: list[float] | None = None  # odds of layout_pool's layouts; None: equal
    track_pool_weights: list[float] | None = None  # odds of track_pool's tracks; None: equal
    max_rounds: int = 2  # truncation: two completed rounds
    sensor_range_m: float = RANGE_M  # the field of view: rays and obstacle features (paper: 300)
    lookahead_features: bool = False  # add curvature and next barricade beyond the sensor (317 in)
    curvature_preview: bool = False  # add the road's curvature 0-250 m ahead of the car (6 more in)
    # Tell the policy its stochastic reward's path: 10 more in (workers/rewards/intent.py).
    intent_features: bool = False  # add the reward path's offset from the mean, 0-200 m ahead
    # The torque command reaches the car through a first-order lag of this time constant, as
    # the synthetic driver's pedal does (workers/rl/pedal_lag.py; its PEDAL_SMOOTHING_S: 0.3).
    torque_lag_s: float = 0.0  # s; 0: the command is the car's torque at once (the paper)
    reward: RewardConfig = field(default_factory=lambda: RewardConfig(mode="stochastic"))
    # A curriculum for the stochastic reward: its paths start at their mean and reach the
    # expert's spread at this minute of training (reward.path_spread rises linearly).
    path_spread_ramp_minutes: float | None = None  # minutes to the full spread (None: at once)
    reference_path: str | None = None  # HumanReference .npz or expert folder; None: build
    expert_seed: int = 0  # seed of the synthetic expert's session and of its GP sample paths
    reward_scale: float = 0.01  # multiplies the reward the learner sees (logs: unscaled)
    # policy
    policy: PolicyKind = "mdn"  # "gaussian": a single Gaussian, for the ablation
    n_components: int = 3  # Gaussians in the mixture (the paper: 3)
    hidden_sizes: tuple[int, ...] = (600, 600)  # units of each hidden layer
    max_variance: float = 1.0 / 16.0  # the paper's sigmoid(3x) / 16
    min_variance: float = 1e-6  # numerical floor: keeps log-probs finite (float32)
    # PPO (CleanRL names)
    learning_rate: float = 3e-4  # Adam step size
    anneal_lr: bool = False  # decay the step size linearly to 0 over total_steps
    # Time-based decay, for runs that a time budget ends: the full step size until the start,
    # then linearly to 0 at the end (minutes of training, the run's clock); None: off.
    lr_decay_start_minutes: float | None = None  # full step size until then (None: 0 minutes)
    lr_decay_end_minutes: float | None = None  # step size 0 from then on (None: no time decay)
    # The step size rises linearly over the run's first N updates: a fine-tune's fresh Adam
    # otherwise moves every weight of a trained policy by about the step size at once.
    lr_warmup_updates: int = 0  # updates to reach the full step size (0: none)
    gamma: float = 0.98  # discount factor
    gae_lambda: float = 0.95  # GAE λ
    update_epochs: int = 5  # passes over each batch
    clip_coef: float = 0.2  # PPO ratio clip ε
    clip_vloss: bool = False  # clip the value loss as well
    norm_adv: bool = True  # normalise advantages per minibatch
    ent_coef: float = 0.005  # entropy bonus coefficient
    vf_coef: float = 0.5  # value loss coefficient
    max_grad_norm: float = 0.5  # gradient norm clip, per network
    target_kl: float | None = None  # stop an update's epochs once approx_kl exceeds it
    bf16_autocast: bool = False  # bf16 MLP trunks in the update (README: speed), fp32 heads
    # batch size (Algorithm 1)
    batch_size: int = 512  # B, transitions per update (initial value when dynamic)
    minibatch_size: int = 256  # MB
    dynamic_batch: bool = True  # False: the fixed-batch ablation
    max_batch_size: int = 16_384  # cap on the dynamic B (memory; 2 rounds ≈ 4,000 steps)
    update_on_completed_rounds: bool = True  # Algorithm 1: update when a car completes rounds
    reset_after_update: bool = False  # Algorithm 1 with one actor resets; see DESIGN notes
    # reference state initialisation
    rsi: bool = True  # False: the no-RSI ablation (start line, fixed start speed)
    rsi_speed_kmh: tuple[float, float] = START_SPEED_RANGE_KMH
    # "expert": start at the expert's speed there, not U(rsi_speed_kmh); see workers/rl/rsi.py
    rsi_speed_mode: Literal["uniform", "expert"] = "uniform"  # start speeds: the paper's, expert's
    start_speed_kmh: float = DEFAULT_START_SPEED_KMH  # start speed without RSI
    # bookkeeping
    checkpoint_every_updates: int = 25  # and all cars start new episodes (exact resume)
    log_every_updates: int = 1  # metrics.jsonl gets every n-th update

    def __post_init__(self) -> None:
        if isinstance(self.reward, dict):
            self.reward = RewardConfig.from_dict(self.reward)
        self.hidden_sizes = tuple(int(h) for h in self.hidden_sizes)
        self.rsi_speed_kmh = (float(self.rsi_speed_kmh[0]), float(self.rsi_speed_kmh[1]))
        self.layout_pool = _names(self.layout_pool, "layout_pool", LAYOUTS)
        self.track_pool = _names(self.track_pool, "track_pool", TRACKS)
        if not 0.0 <= self.torque_lag_s <= MAX_TORQUE_LAG_S:
            raise UserError(
                f"torque_lag_s must be within 0-{MAX_TORQUE_LAG_S:g} s (0: no lag; the "
                f"synthetic driver's pedal: 0.3), got {self.torque_lag_s}"
            )
        if not 10.0 <= self.sensor_range_m <= MAX_SENSOR_RANGE_M:
            raise UserError(f"sensor_range_m must be within 10-{MAX_SENSOR_RANGE_M:.0f} m")
        if self.layout_bank_seeds < 1:
            raise UserError("layout_bank_seeds must be at least 1")
        self.layout_pool_weights = _odds(self.layout_pool_weights, self.layout_pool, "layout")
        self.track_pool_weights = _odds(self.track_pool_weights, self.track_pool, "track")
        if self.rsi_speed_mode not in RSI_SPEED_MODES:
            raise UserError(
                f"unknown rsi_speed_mode {self.rsi_speed_mode!r}; use one of {RSI_SPEED_MODES}"
            )
        if self.policy not in ("mdn", "gaussian"):
            raise UserError(f"unknown policy {self.policy!r}; use 'mdn' or 'gaussian'")
        if self.policy == "gaussian":
            self.n_components = 1
        if self.minibatch_size % self.num_envs != 0:
            raise UserError(
                f"minibatch_size {self.minibatch_size} must be a multiple of num_envs "
                f"{self.num_envs} (the batch grows in whole minibatches); e.g. num_envs 16"
            )
        if self.batch_size % self.minibatch_size != 0:
            raise UserError("batch_size must be a multiple of minibatch_size")
        if self.total_steps <= 0:
            raise UserError("total_steps must be positive")
        for name in ("torch_threads", "update_threads", "sim_threads"):
            if getattr(self, name) < 1:
                raise UserError(f"{name} must be 1 or more")
        start, end = self.lr_decay_start_minutes, self.lr_decay_end_minutes
        if start is not None and end is None:
            raise UserError("lr_decay_start_minutes needs lr_decay_end_minutes (the step's 0)")
        if end is not None and not 0.0 <= (start or 0.0) < end:
            raise UserError(
                f"lr_decay_end_minutes ({end:g}) must be after lr_decay_start_minutes "
                f"({start or 0.0:g}), and the start 0 or more"
            )
        if self.lr_warmup_updates < 0:
            raise UserError("lr_warmup_updates must be 0 (none) or more, e.g. 20")
        if not 0.0 < self.rsi_speed_kmh[0] <= self.rsi_speed_kmh[1]:
            raise UserError("rsi_speed_kmh must be (low, high) with 0 < low <= high")
        if self.intent_features and self.reward.mode != "stochastic":
            raise UserError(
                "intent_features tells the policy its stochastic reward's path: train with "
                "--mode stochastic (the deterministic reward has one path, the mean)"
            )
        ramp = self.path_spread_ramp_minutes
        if ramp is not None and not ramp > 0.0:
            raise UserError(
                f"path_spread_ramp_minutes must be more than 0 minutes (None: the full spread "
                f"from the start), got {ramp:g}"
            )
        if ramp is not None and self.reward.mode != "stochastic":
            raise UserError(
                "path_spread_ramp_minutes ramps the stochastic reward's paths: train with "
                "--mode stochastic, or drop it"
            )
        if self.intent_features and (self.layout_pool or self.track_pool):
            raise UserError(
                "intent_features needs one road (its expert's paths); drop --layout-pool "
                "and --track-pool, or the intent features"
            )

    def path_spread_at(self, minutes: float) -> float:
        """The stochastic reward's path_spread after `minutes` of training under the ramp."""
        ramp = self.path_spread_ramp_minutes
        return 1.0 if ramp is None else min(1.0, max(0.0, minutes / ramp))

    def lr_decay_factor(self, minutes: float) -> float:
        """The step size's share after `minutes` of training under the time-based decay:
        1 until lr_decay_start_minutes, then linearly to 0 at lr_decay_end_minutes."""
        end = self.lr_decay_end_minutes
        if end is None:
            return 1.0
        start = self.lr_decay_start_minutes or 0.0
        return min(1.0, max(0.0, (end - minutes) / (end - start)))

    def lr_warmup_factor(self, update: int) -> float:
        """The step size's share in the run's update number `update` (0 = the first)."""
        n = self.lr_warmup_updates
        return 1.0 if n <= 0 else min(1.0, (update + 1) / n)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["hidden_sizes"] = list(self.hidden_sizes)
        d["rsi_speed_kmh"] = list(self.rsi_speed_kmh)
        return d

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise UserError(f"unknown training options {unknown}; known: {sorted(known)}")
        return cls(**data)


def _names(value: Any, field_name: str, known: tuple[str, ...]) -> list[str] | None:
    """A pool as a list of known names (a comma-separated string is accepted); None stays."""
    if value is None:
        return None
    items = value.split(",") if isinstance(value, str) else list(value)
    names = [str(v).strip() for v in items if str(v).strip()]
    if not names:
        raise UserError(f"{field_name} is empty: give names (e.g. {known[0]}) or None")
    unknown = [n for n in names if n not in known]
    if unknown:
        raise UserError(f"{field_name}: unknown {unknown}; choose from {', '.join(known)}")
    return list(dict.fromkeys(names))  # each name once, in the given order


def _odds(weights: Any, pool: list[str] | None, what: str) -> list[float] | None:
    """A pool's weights as floats, one per name of the pool and all positive; None stays."""
    if weights is None:
        return None
    try:
        odds = [float(w) for w in (weights.split(",") if isinstance(weights, str) else weights)]
    except (TypeError, ValueError):
        raise UserError(f"{what}_pool_weights must be numbers, e.g. [1, 3, 1, 1]") from None
    if pool is None or len(odds) != len(pool):
        raise UserError(
            f"{what}_pool_weights needs one weight per {what} of {what}_pool ({pool}), "
            "e.g. [1, 3, 1, 1]"
        )
    if min(odds) <= 0.0:
        raise UserError(f"{what}_pool_weights must all be positive")
    return odds


def parse_sets(items: list[str]) -> dict[str, Any]:
    """`KEY=VALUE` overrides of TrainConfig fields; VALUE is JSON, else a bare string."""
    import json

    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise UserError(f"--set {item!r}: write KEY=VALUE, e.g. --set ent_coef=0.01")
        key, raw = item.split("=", 1)
        try:
            out[key.strip()] = json.loads(raw)
        except json.JSONDecodeError:
            out[key.strip()] = raw  # a bare string such as a path
    return out
