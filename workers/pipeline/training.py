"""A training on the real simulator: the expert's reward, the batched env, the Trainer.

With `TrainConfig.layout_pool` / `track_pool` set, every episode drives a road drawn anew
from a bank (README "Training for generalization"): each road of the bank has its own
expert (the synthetic expert driving that road, GP fitted, cached), and the car's reward
and reference-state start come from the expert of the road it was given. Without a pool
the training is exactly the one-road training it always was.
"""

from __future__ import annotations

import copy
import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from workers.errors import UserError
from workers.pipeline.expert import Expert, human_band, training_expert

if TYPE_CHECKING:
    from workers.rl.callbacks import Callback
    from workers.rl.config import TrainConfig
    from workers.rl.rsi import ReferenceStateSampler
    from workers.rl.train import Trainer
    from workers.sim.pooled import Road

# Layout seeds of the training bank: 1000, 1001, ... The evaluation's generalization seeds
# (0-4, issue 14) are then roads the agent has never driven.
LAYOUT_BANK_SEED0 = 1000
MIN_EXPERT_ROUNDS = 2  # a road whose expert drives fewer recorded rounds leaves the bank
POOL_FILE = "expert_pool.json"  # in the run folder: the bank's roads, weights, cache folders


def training_env(config: TrainConfig, reward_fn: Any, num_envs: int | None = None) -> Any:
    """The batched simulator with the reward plugged in and autoreset off (the trainer
    resets finished cars itself, with reference state initialisation)."""
    import workers.sim as sim

    return sim.BatchedDrivingEnv(
        num_envs or config.num_envs,
        track=config.track,
        layout=config.layout,
        layout_seed=config.layout_seed,
        reward_fn=reward_fn,
        max_rounds=config.max_rounds,
        autoreset_mode="disabled",
        sensor_range_m=config.sensor_range_m,
        lookahead_features=config.lookahead_features,
        curvature_preview=config.curvature_preview,
    )


# --- the road pool ----------------------------------------------------------------------
def pool_roads(config: TrainConfig) -> tuple[list[Road], list[float]] | None:
    """The bank of roads a pooled training draws from, with each road's probability; None
    without a pool. A track is drawn (by `track_pool_weights`, else uniformly), then a layout
    (by `layout_pool_weights`), then one of its `layout_bank_seeds` seeds (seeded generators
    only, uniformly), so paper17 is not drowned by seeds."""
    from workers.sim.layouts import SEEDED_LAYOUTS
    from workers.sim.pooled import Road

    if config.layout_pool is None and config.track_pool is None:
        return None
    tracks = config.track_pool or [config.track]
    layouts = config.layout_pool or [config.layout]
    odds = config.layout_pool_weights or [1.0] * len(layouts)
    layout_p = [w / sum(odds) for w in odds]
    track_odds = config.track_pool_weights or [1.0] * len(tracks)
    track_p = [w / sum(track_odds) for w in track_odds]
    roads: list[Road] = []
    weights: list[float] = []
    for track, p_track in zip(tracks, track_p, strict=True):
        for layout, p_layout in zip(layouts, layout_p, strict=True):
            if layout not in SEEDED_LAYOUTS:
                seeds: list[int | None] = [None]
            elif config.layout_pool is None:
                seeds = [config.layout_seed]  # only tracks are pooled: the layout as given
            else:
                seeds = [LAYOUT_BANK_SEED0 + k for k in range(config.layout_bank_seeds)]
            for seed in seeds:
                roads.append(Road(track, layout, seed))
                weights.append(p_track * p_layout / len(seeds))
    return roads, weights


def bank_expert(road: Road, config: TrainConfig) -> Expert | None:
    """The expert of one road of the bank: `workers.pipeline.road_expert` (the participant
    chosen as expert on the run's own road drives this one; cached, shared with evaluation).
    None when that expert records fewer than MIN_EXPERT_ROUNDS rounds there (its session
    ended in a crash): the road then leaves the bank (listed in POOL_FILE)."""
    from workers.pipeline.road_expert import cached_meta, road_expert

    home = (config.track, config.layout, config.layout_seed)
    expert = road_expert(road.track, road.layout, road.layout_seed, config.expert_seed,
                         chosen_on=home)  # fmt: skip
    meta = cached_meta(road.track, road.layout, road.layout_seed, config.expert_seed)
    if meta is not None and int(meta.get("rounds", MIN_EXPERT_ROUNDS)) < MIN_EXPERT_ROUNDS:
        return None
    return expert


def rsi_sampler(expert: Expert, config: TrainConfig) -> ReferenceStateSampler:
    """The expert's start states with the run's start speeds: U(config.rsi_speed_kmh) (a
    cached expert holds the default range), or the expert's own speed at the start station
    (`rsi_speed_mode="expert"`). A copy: the expert may be shared (cache, tests)."""
    rsi = copy.copy(expert.rsi)
    rsi.speed_range_kmh = config.rsi_speed_kmh
    if config.rsi_speed_mode == "expert":
        ref = expert.reference
        rsi.use_expert_speed(ref.grid_step_m, ref.V_mean, ref.track_length_m)
    return rsi


def pool_experts(
    config: TrainConfig,
    roads: Sequence[Road],
    *,
    home: Expert | None = None,
    given: Mapping[Road, Expert] | None = None,
    progress: bool = True,
) -> list[Expert | None]:
    """One expert per road of the bank: `given` ones first, the run's own expert for its own
    road, the cache, else built (seconds each on a quiet machine: a progress bar shows it)."""
    from tqdm import tqdm

    from workers.sim.pooled import Road

    home_road = Road(config.track, config.layout, config.layout_seed)
    given = dict(given or {})
    out: list[Expert | None] = []
    bar = tqdm(roads, desc="experts of the road bank", unit="road", disable=not progress,
               leave=False)  # fmt: skip
    for road in bar:
        bar.set_postfix_str(road.key)
        if road in given:
            out.append(given[road])
        elif home is not None and road == home_road:
            out.append(home)
        else:
            out.append(bank_expert(road, config))
    bar.close()
    return out


@dataclass
class PooledStartSampler:
    """Reference state initialisation on a road pool: each car's road is drawn (with the
    pool's weights, from the trainer's generator) and its start comes from that road's
    expert drives; the road travels to the env as the `road` reset option."""

    samplers: list[ReferenceStateSampler]
    weights: np.ndarray
    road_ids: np.ndarray  # pool index of each sampler's road

    def sample(self, n: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        pick = rng.choice(len(self.samplers), size=n, p=self.weights)
        out = {
            "road": self.road_ids[pick],
            "station_m": np.zeros(n),
            "track_position_m": np.zeros(n),
            "speed_kmh": np.zeros(n),
            "heading_rad": np.zeros(n),
        }
        for k in np.unique(pick):
            sel = pick == k
            starts = self.samplers[int(k)].sample(int(sel.sum()), rng)
            for key, values in starts.items():
                out[key][sel] = values
        return out


def pooled_setup(
    config: TrainConfig,
    out_dir: Path,
    home: Expert,
    given: Mapping[Road, Expert] | None = None,
    progress: bool = True,
) -> tuple[Any, PooledStartSampler | None]:
    """The pooled env (one reward per road, each against its own expert) and its RSI."""
    from workers.rewards import DrivingReward
    from workers.sim.pooled import PooledDrivingEnv

    pool = pool_roads(config)
    assert pool is not None
    roads, weights = pool
    experts = pool_experts(config, roads, home=home, given=given, progress=progress)
    kept = [i for i, e in enumerate(experts) if e is not None]
    if not kept:
        raise ValueError("no road of the pool has an expert that completes its rounds")
    dropped = [roads[i].key for i in range(len(roads)) if experts[i] is None]
    roads = [roads[i] for i in kept]
    w = np.array([weights[i] for i in kept])
    w /= w.sum()
    used = [experts[i] for i in kept]
    rewards = [DrivingReward(e.reference.paths(config.reward.mode), config.reward) for e in used]  # type: ignore[union-attr]
    env = PooledDrivingEnv(config.num_envs, roads, rewards, w, config.max_rounds,
                           autoreset_mode="disabled",
                           sensor_range_m=config.sensor_range_m,
                           lookahead_features=config.lookahead_features,
                           curvature_preview=config.curvature_preview)  # fmt: skip
    record = {
        "roads": [r.key for r in roads],
        "weights": [float(x) for x in w],
        "left_out": dropped,
        "expert_seed": config.expert_seed,
    }
    (out_dir / POOL_FILE).write_text(json.dumps(record, indent=2))
    rsi = None
    if config.rsi:
        samplers = [rsi_sampler(e, config) for e in used]  # type: ignore[arg-type]
        rsi = PooledStartSampler(samplers, w, np.arange(len(roads)))
    return env, rsi


def setup_training(
    config: TrainConfig,
    out_dir: str | Path,
    *,
    expert: Expert | None = None,
    meta: dict[str, str] | None = None,
    road_experts: Mapping[Road, Expert] | None = None,
    progress: bool = True,
) -> Trainer:
    """A Trainer on the real simulator; `expert` default: `training_expert(config, out_dir)`
    (cached in the output folder). With a road pool, `road_experts` gives experts of some
    roads of the bank (tests); the others come from the cache or are built (`progress`:
    a bar on stderr while building)."""
    from workers.rewards import DrivingReward
    from workers.rl.pedal_lag import with_torque_lag
    from workers.rl.train import Trainer

    if expert is None:
        expert = training_expert(config, out_dir)
    if pool_roads(config) is None:
        reward_fn = DrivingReward(expert.reference.paths(config.reward.mode), config.reward)
        env = with_torque_lag(training_env(config, reward_fn), config.torque_lag_s)
        if config.intent_features:
            from workers.rl.intent_env import IntentObservation

            env = IntentObservation(env, reward_fn)
        rsi = rsi_sampler(expert, config) if config.rsi else None
        return Trainer(config, out_dir, env, rsi, human_band(expert), meta)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    env, pooled_rsi = pooled_setup(config, out, expert, road_experts, progress)
    env = with_torque_lag(env, config.torque_lag_s)
    # The checkpoint carries the run's own road's band (config.track/layout), as before.
    return Trainer(config, out, env, pooled_rsi, human_band(expert), meta)  # type: ignore[arg-type]


def train(
    config: TrainConfig,
    out_dir: str | Path,
    *,
    callbacks: Iterable[Callback] = (),
    resume: str | Path | None = None,
    expert: Expert | None = None,
    meta: dict[str, str] | None = None,
    init_policy: str | Path | None = None,
) -> dict[str, Any]:
    """Set up a training and run it to config.total_steps (or until a callback stops it);
    returns the summary that `workers.rl.train.train` writes to summary.json.

    `init_policy`: start from the weights of another checkpoint's policy (a fine-tune, e.g.
    of the shipped agent, which holds no optimiser state and so cannot be resumed); the
    optimiser, step count and batch size start afresh."""
    from workers.rl.train import train as run_trainer

    if init_policy is not None and resume is not None:
        raise UserError("give either --resume (continue a run) or --init-policy (a new run)")
    trainer = setup_training(config, out_dir, expert=expert, meta=meta)
    if init_policy is not None:
        load_policy_weights(trainer.policy, init_policy, trainer.config)
    return run_trainer(trainer, callbacks, resume=resume)


def load_policy_weights(
    policy: Any, checkpoint: str | Path, config: TrainConfig | None = None
) -> list[str]:
    """Copy a checkpoint's policy weights into `policy`, which must have the same shapes,
    except that this run's state may have inputs the checkpoint's lacks (road features that
    are on here, `config`): their columns of the three networks' first layers start at
    zero, so the policy acts exactly as the checkpoint's until it learns to use them.
    Returns the names of those new inputs."""
    from workers.rl.checkpoint import load_checkpoint
    from workers.rl.config import TrainConfig
    from workers.rl.inputs import input_names

    path = Path(checkpoint)
    if not path.is_file():
        raise UserError(f"no checkpoint at {path}; give a .pt file written by drivelab train")
    state = load_checkpoint(path)
    weights = dict(state["model"])
    mine = policy.state_dict()
    added: list[str] = []
    if config is not None:
        theirs = TrainConfig.from_dict(state["config"])
        old = input_names(theirs)
        new = input_names(config)
        dropped = [n for n in old if n not in new]
        if dropped:
            raise UserError(
                f"{path.name}'s policy reads inputs this run's state lacks "
                f"({', '.join(dropped[:3])}...): turn on the same lookahead_features / "
                "curvature_preview / intent_features as the checkpoint"
            )
        added = [n for n in new if n not in old]
        if added:
            cols = [new.index(n) for n in old]
            for key, w in list(weights.items()):
                # The first layer of each network: (hidden, inputs).
                if key.endswith(".0.weight") and w.ndim == 2 and w.shape[1] == len(old):
                    wide = w.new_zeros((w.shape[0], len(new)))
                    wide[:, cols] = w
                    weights[key] = wide
    wrong = sorted(
        k for k in set(mine) | set(weights)
        if k not in mine or k not in weights or mine[k].shape != weights[k].shape
    )  # fmt: skip
    if wrong:
        raise UserError(
            f"{path.name}'s policy does not fit this run's ({', '.join(wrong[:3])}...): "
            "use the same policy, n_components and hidden_sizes as the checkpoint"
        )
    policy.load_state_dict(weights)
    return added
