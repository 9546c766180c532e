"""Training on a road pool: a tiny run updates, and each car's reward and start come from
the expert of the road it was given (hand-made experts that differ per road, so a reward
or a start taken from another road's expert shows)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import workers.sim as sim
from workers.errors import UserError
from workers.pipeline.expert import Expert
from workers.pipeline.training import POOL_FILE, pool_roads, setup_training
from workers.rewards.config import PAPER_C1_PER_M
from workers.rewards.reference import HumanReference
from workers.rl.config import TrainConfig
from workers.rl.rsi import ReferenceStateSampler
from workers.rl.train import train as run_trainer
from workers.sim.pooled import Road

# Per road: the expert's constant track position (m) and speed (km/h), and the stretch of
# road (m) where its recorded drives, hence its reference starts, lie; all clear of the
# barricades of the lane.
EXPERTS = {
    Road("paper", "paper17"): (3.0, 50.0, (400.0, 420.0)),
    Road("paper", "none"): (-3.0, 60.0, (1000.0, 1020.0)),
    Road("gen314", "paper17"): (-2.5, 70.0, (440.0, 460.0)),
    Road("gen314", "none"): (2.5, 80.0, (2000.0, 2020.0)),
}


def hand_expert(road: Road) -> Expert:
    d, v, (lo, hi) = EXPERTS[road]
    length = sim.get_track(road.track).length_m
    g = round(length)
    reference = HumanReference(
        grid_step_m=length / g, track_length_m=length,
        D_mean=np.full(g, d), D_std=np.full(g, 0.3), V_mean=np.full(g, v), V_std=np.full(g, 3.0),
        D_samples=np.full((3, g), d), V_samples=np.full((3, g), v),
    )  # fmt: skip
    stations = np.linspace(lo, hi, 21)
    rsi = ReferenceStateSampler(stations, np.full(21, d), np.zeros(21), (40.0, 60.0), length)
    return Expert(reference, rsi, None)


def tiny_config(**kw) -> TrainConfig:
    base = dict(
        track_pool=["paper", "gen314"], layout_pool=["paper17", "none"], num_envs=8,
        hidden_sizes=(16, 16), batch_size=64, minibatch_size=32, dynamic_batch=False,
        total_steps=192, checkpoint_every_updates=2,
    )  # fmt: skip
    return TrainConfig(**{**base, **kw})


def trainer_for(config: TrainConfig, out: Path):
    given = {road: hand_expert(road) for road in EXPERTS}
    home = given[Road(config.track, config.layout, config.layout_seed)]
    return setup_training(config, out, expert=home, road_experts=given, progress=False)


def test_the_pool_is_none_without_pools_and_a_bank_with_them() -> None:
    assert pool_roads(TrainConfig()) is None
    roads, weights = pool_roads(tiny_config())
    assert set(roads) == set(EXPERTS) and np.isclose(sum(weights), 1.0)
    config = TrainConfig(layout_pool=["paper17", "gaussian"], layout_bank_seeds=3)
    roads, weights = pool_roads(config)
    assert roads[0] == Road("paper", "paper17") and weights[0] == pytest.approx(0.5)
    assert [r.layout_seed for r in roads[1:]] == [1000, 1001, 1002]  # unseen by evaluation
    assert weights[1] == pytest.approx(0.5 / 3)


def shares(roads: list[Road], weights: list[float], by: str) -> dict[str, float]:
    """The bank's probability summed per track or per layout."""
    out: dict[str, float] = {}
    for road, w in zip(roads, weights, strict=True):
        out[getattr(road, by)] = out.get(getattr(road, by), 0.0) + w
    return out


def test_layout_weights_set_each_layouts_share_of_the_bank() -> None:
    config = TrainConfig(
        track_pool=["paper", "gen314"], layout_pool=["paper17", "alternating", "gaussian"],
        layout_pool_weights=[1, 2, 1], layout_bank_seeds=2,
    )  # fmt: skip
    roads, weights = pool_roads(config)
    share = shares(roads, weights, "layout")
    assert share == pytest.approx({"paper17": 0.25, "alternating": 0.5, "gaussian": 0.25})
    assert np.isclose(sum(weights), 1.0)
    with pytest.raises(UserError, match="one weight per layout"):
        TrainConfig(layout_pool=["paper17", "gaussian"], layout_pool_weights=[1.0])
    with pytest.raises(UserError, match="one weight per layout"):
        TrainConfig(layout_pool_weights=[1.0])  # no pool to weigh
    with pytest.raises(UserError, match="positive"):
        TrainConfig(layout_pool=["paper17", "gaussian"], layout_pool_weights=[1.0, 0.0])
    with pytest.raises(UserError, match="rsi_speed_mode"):
        TrainConfig(rsi_speed_mode="fast")  # type: ignore[arg-type]


def test_track_weights_set_each_tracks_share_and_layouts_share_within_it() -> None:
    config = TrainConfig(
        track_pool=["paper", "gen314", "proc-0"], track_pool_weights=[2, 1, 1],
        layout_pool=["paper17", "gaussian"], layout_pool_weights=[1, 3], layout_bank_seeds=3,
    )  # fmt: skip
    roads, weights = pool_roads(config)
    track_share = shares(roads, weights, "track")
    assert track_share == pytest.approx({"paper": 0.5, "gen314": 0.25, "proc-0": 0.25})
    got = dict(zip(roads, weights, strict=True))
    assert got[Road("paper", "paper17")] == pytest.approx(0.5 * 0.25)
    assert got[Road("proc-0", "gaussian", 1002)] == pytest.approx(0.25 * 0.75 / 3)
    # without weights the tracks share equally, as before
    equal = dict(zip(*pool_roads(TrainConfig(track_pool=["paper", "gen314"])), strict=True))
    assert equal[Road("gen314", "paper17")] == pytest.approx(0.5)
    with pytest.raises(UserError, match="one weight per track"):
        TrainConfig(track_pool=["paper", "gen314"], track_pool_weights=[1.0])
    with pytest.raises(UserError, match="one weight per track"):
        TrainConfig(track_pool_weights=[1.0])  # no pool to weigh
    with pytest.raises(UserError, match="track_pool_weights must be numbers"):
        TrainConfig(track_pool=["paper", "gen314"], track_pool_weights=["1", "x"])
    with pytest.raises(UserError, match="track_pool_weights must all be positive"):
        TrainConfig(track_pool=["paper", "gen314"], track_pool_weights=[1.0, -1.0])


def test_expert_speed_starts_come_from_each_roads_expert(tmp_path: Path) -> None:
    trainer = trainer_for(tiny_config(rsi_speed_mode="expert"), tmp_path / "run")
    starts = trainer.rsi.sample(400, np.random.default_rng(0))
    for r, road in enumerate(trainer.env.roads):
        _, v, _ = EXPERTS[road]
        speeds = starts["speed_kmh"][starts["road"] == r]
        assert speeds.size and speeds.min() >= 0.85 * v - 1e-9 and speeds.max() <= 1.15 * v + 1e-9
    # the shared experts keep their own (uniform) starts: the run's setting is on a copy
    assert hand_expert(Road("paper", "paper17")).rsi.speed_mode == "uniform"
    home = trainer_for(tiny_config(), tmp_path / "run2").rsi.samplers[0]
    assert home.speed_mode == "uniform"


@pytest.mark.parametrize("mode", ["deterministic", "stochastic"])
def test_reward_and_start_come_from_the_drawn_roads_expert(tmp_path: Path, mode: str) -> None:
    config = tiny_config()
    config.reward.mode = mode
    trainer = trainer_for(config, tmp_path / "run")
    env = trainer.env
    seen: set[int] = set()
    for episode in range(3):
        obs = trainer._reset(np.ones(env.num_envs, dtype=bool), seed=episode)
        assert obs.shape == (env.num_envs, 310)
        info = env._infos(None)
        roads = info["road"].copy()
        seen.update(roads.tolist())
        for i, r in enumerate(roads):
            d, _, (lo, hi) = EXPERTS[env.roads[r]]
            # RSI: the start is one of that road's expert samples.
            assert lo - 1e-6 <= info["s"][i] <= hi + 1e-6 and info["D"][i] == pytest.approx(d)
        for _ in range(5):
            _, _, term, _, info = env.step(np.tile([0.0, 0.2], (env.num_envs, 1)))
            terms = info["reward_terms"]
            for i, r in enumerate(roads):
                d, v, _ = EXPERTS[env.roads[r]]
                want_d = -PAPER_C1_PER_M * abs(d - info["D"][i])
                want_v = v - abs(v - info["V"][i])
                assert terms["track_position_match"][i] == pytest.approx(want_d)
                assert terms["speed_match"][i] == pytest.approx(want_v)
            assert not term.any()
    assert len(seen) >= 3  # 24 draws over the 4 roads of the bank


def test_a_tiny_pooled_training_runs_updates(tmp_path: Path) -> None:
    out = tmp_path / "run"
    summary = run_trainer(trainer_for(tiny_config(), out))
    assert summary["updates"] >= 3 and summary["global_step"] >= 192
    pool = json.loads((out / POOL_FILE).read_text())
    assert set(pool["roads"]) == {r.key for r in EXPERTS} and not pool["left_out"]
    rows = [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines()]
    losses = [v for r in rows for k, v in r.items() if k.startswith("losses/")]
    assert losses and np.all(np.isfinite(losses))


def test_a_pooled_run_resumes_exactly(tmp_path: Path) -> None:
    # 4 updates straight, or 2 (a checkpoint) then resumed for 2: the same weights, since
    # the roads are drawn from the checkpointed generators.
    import torch

    full = tiny_config(total_steps=4 * 64)
    a = trainer_for(full, tmp_path / "a")
    run_trainer(a)
    b = trainer_for(tiny_config(total_steps=2 * 64), tmp_path / "b")
    run_trainer(b)
    c = trainer_for(full, tmp_path / "c")
    run_trainer(c, resume=tmp_path / "b/checkpoints/last.pt")
    assert a.update == c.update == 4
    for pa, pc in zip(a.policy.parameters(), c.policy.parameters(), strict=True):
        torch.testing.assert_close(pa, pc, rtol=0, atol=0)


def test_the_train_command_takes_the_pools_as_comma_lists() -> None:
    from workers.cli.main import build_parser
    from workers.cli.train import config_from_args
    from workers.errors import UserError

    args = build_parser().parse_args(
        ["train", "--layout-pool", "paper17,alternating,gaussian,clusters",
         "--track-pool", "paper,gen314", "--layout-bank-seeds", "2", "--sensor-range-m", "500"]
    )  # fmt: skip
    cfg = config_from_args(args)
    assert cfg.layout_pool == ["paper17", "alternating", "gaussian", "clusters"]
    assert cfg.track_pool == ["paper", "gen314"] and cfg.sensor_range_m == 500.0
    assert len(pool_roads(cfg)[0]) == 2 * (1 + 3 * 2)
    assert config_from_args(build_parser().parse_args(["train"])).layout_pool is None
    with pytest.raises(UserError, match="unknown"):
        config_from_args(build_parser().parse_args(["train", "--layout-pool", "paper17,zigzag"]))
