"""The learner on the real simulator: training loop, checkpoint, evaluation, the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import workers.sim as sim
from workers.cli.main import main
from workers.rewards import HumanReference


def flat_reference(path: Path, d_m: float = 3.0, v_kmh: float = 70.0) -> Path:
    """A stand-in expert: right lane, constant speed, over the paper track's lap."""
    length = sim.get_track("paper").length_m
    g = round(length)
    rng = np.random.default_rng(0)
    HumanReference(
        grid_step_m=length / g, track_length_m=length,
        D_mean=np.full(g, d_m), D_std=np.full(g, 0.4),
        V_mean=np.full(g, v_kmh), V_std=np.full(g, 4.0),
        D_samples=d_m + 0.4 * rng.standard_normal((4, g)),
        V_samples=v_kmh + 4.0 * rng.standard_normal((4, g)),
    ).save(path)  # fmt: skip
    return path


def short_training(tmp_path: Path, *flags: str) -> Path:
    """A 512-step real-simulator training on `flat_reference` with extra `drivelab train`
    flags; returns its last checkpoint."""
    ref = flat_reference(tmp_path / "ref.npz")
    run = tmp_path / "run"
    rc = main([
        "train", "--steps", "512", "--out", str(run), "--reference", str(ref),
        "--num-envs", "8", "--set", "hidden_sizes=[32,32]", "--set", "batch_size=256",
        "--no-progress", *flags,
    ])  # fmt: skip
    assert rc == 0
    return run / "checkpoints" / "last.pt"


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("train")
    ref = flat_reference(out / "ref.npz")
    rc = main([
        "train", "--steps", "1024", "--out", str(out / "run"), "--reference", str(ref),
        "--num-envs", "8", "--set", "hidden_sizes=[64,64]", "--set", "batch_size=512",
        "--no-progress",
    ])  # fmt: skip
    assert rc == 0
    return out / "run"


def test_cli_train_on_the_simulator(trained: Path) -> None:
    rows = [json.loads(x) for x in (trained / "metrics.jsonl").read_text().splitlines()]
    assert len(rows) == 2 and rows[-1]["global_step"] == 1024
    assert rows[-1]["charts/episodes"] >= 1  # random driving crashes quickly
    ends = sum(rows[-1][f"charts/end_reason/{r}"] for r in
               ("collision", "off_road", "too_slow", "wrong_way", "rounds_completed"))  # fmt: skip
    assert ends == rows[-1]["charts/episodes"]
    assert (trained / "expert" / "reference.npz").is_file()


def test_cli_evaluate_json_and_png(trained: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ckpt = trained / "checkpoints" / "last.pt"
    png = trained / "cmp.png"
    # The scorecard's reference drivers take minutes: tests/pipeline checks it on a tiny case.
    rc = main(["evaluate", str(ckpt), "--rounds", "1", "--json", "--no-scorecard", "--out",
               str(png)])  # fmt: skip
    assert rc == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in ("rounds_completed", "collisions", "D_in_band", "V_in_band", "speed_bias_kmh"):
        assert key in out
    assert out["rounds_completed"] == 0 and 0.0 <= out["D_in_band"] <= 1.0
    assert png.stat().st_size > 10_000


def test_cli_errors_name_the_fix(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["evaluate", str(tmp_path / "nope.pt")]) == 2
    assert "pass the path" in capsys.readouterr().err
    assert main(["train", "--steps", "10", "--num-envs", "5", "--out", str(tmp_path)]) == 2
    assert "multiple of num_envs" in capsys.readouterr().err


@pytest.mark.slow
def test_short_training_on_an_easy_stretch_improves_the_return(tmp_path: Path) -> None:
    """No barricades, a right-lane 70 km/h reference, starts anywhere on the lap: within a
    few minutes the agent learns to hold speed and lane, and the return per step rises."""
    from workers.rewards import DrivingReward, RewardConfig
    from workers.rl.config import TrainConfig
    from workers.rl.rsi import ReferenceStateSampler
    from workers.rl.train import Trainer

    ref = HumanReference.load(flat_reference(tmp_path / "ref.npz"))
    cfg = TrainConfig(
        total_steps=60_000, seed=2, num_envs=16, layout="none",
        reward=RewardConfig(mode="deterministic"), reward_scale=0.01, bf16_autocast=True,
    )  # fmt: skip
    reward = DrivingReward(ref.paths("deterministic"), cfg.reward)
    env = sim.BatchedDrivingEnv(16, layout="none", reward_fn=reward, autoreset_mode="disabled")
    trainer = Trainer(cfg, tmp_path, env, ReferenceStateSampler.from_reference(ref))
    trainer.run()
    rows = [json.loads(x) for x in (tmp_path / "metrics.jsonl").read_text().splitlines()]

    def per_step(rs: list[dict]) -> float:
        # reward per step over whole rollouts (terms sum to the reward)
        keys = [k for k in rs[0] if k.startswith("rewards/")]
        return float(np.mean([sum(r[k] for k in keys) for r in rs]))

    first, last = per_step(rows[:5]), per_step(rows[-5:])
    assert last > first + 20.0, (first, last)


def test_cli_resume_continues_the_step_count(trained: Path, tmp_path: Path) -> None:
    ckpt = trained / "checkpoints" / "last.pt"
    out = tmp_path / "resumed"
    import shutil

    shutil.copytree(trained / "expert", out / "expert")
    rc = main(["train", "--resume", str(ckpt), "--steps", "1536", "--out", str(out),
               "--no-progress"])  # fmt: skip
    assert rc == 0
    rows = [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines()]
    assert rows[0]["update"] == 3 and rows[-1]["global_step"] == 1536


def test_cli_resume_refuses_a_time_budget_the_checkpoint_has_used(
    trained: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """--minutes counts the checkpoint's own training time: a budget it has already used
    is one line that says so, not a run that trains nothing."""
    ckpt = trained / "checkpoints" / "last.pt"
    rc = main(["train", "--resume", str(ckpt), "--minutes", "0.00001", "--steps", "1536",
               "--out", str(tmp_path / "r"), "--no-progress"])  # fmt: skip
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert "has already trained" in err and "--minutes" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "r" / "metrics.jsonl").exists()


def test_evaluate_pretrained_reproduces_its_benchmark() -> None:
    """The shipped agent, driven as the benchmark drove it at its last evaluation point (the
    final policy, deterministic, 2 rounds from the start line), gives the numbers recorded
    beside it in bench.json. (The final 7-round test is the same code with 7 rounds; 2 keep
    this test short.)"""
    from workers.cli.evaluate import PRETRAINED
    from workers.pipeline.evaluation import evaluate_checkpoint

    bench = json.loads((PRETRAINED.parent / "bench.json").read_text())
    det = bench["curve"][-1]
    assert det["env_steps"] == bench["env_steps"]  # the last point is the shipped policy
    rounds = int(det["rounds_completed"])
    res = evaluate_checkpoint(PRETRAINED, rounds, "deterministic", fit_gp=False).result
    assert res.rounds_completed == rounds and res.collisions == det["collisions"]
    assert res.steps == det["steps"] and res.end_reasons == det["end_reasons"]
    for key in ("D_in_band", "V_in_band", "speed_bias_kmh", "D_mae_m"):
        assert getattr(res, key) == pytest.approx(det[key], abs=1e-6), key


@pytest.mark.slow
@pytest.mark.parametrize("best", ["last", "first"])
def test_bench_smoke(
    best: str, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from workers.rl import bench

    if best == "first":  # a validated policy from before the end: tested on its own
        monkeypatch.setattr(bench, "best_point", lambda points: points[0])

    ref = flat_reference(tmp_path / "ref.npz")
    rc = bench.main(["--minutes", "0.05", "--eval-every", "0.02", "--out", str(tmp_path / "b"),
                     "--reference", str(ref), "--set", "hidden_sizes=[32,32]",
                     "--no-scorecard"])  # fmt: skip
    assert rc == 0
    last = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    keys = {"minutes", "env_steps", "rounds_completed", "collisions", "D_in_band", "V_in_band",
            "speed_bias_kmh"}  # fmt: skip
    assert set(last) == keys | {"validated", "seeds", "seed", "driver", "kind"}
    assert set(last["validated"]) == keys  # the best validated policy, tested the same way
    report = json.loads((tmp_path / "b" / "bench.json").read_text())
    assert report["validated"]["minutes"] == report["best_point"]["minutes"]
    if best == "first":
        assert report["validated"]["env_steps"] == 0 < report["env_steps"]  # the first point
    for name in ("learning_curve.png", "comparison_deterministic.png", "agent.pt", "bench.json"):
        assert (tmp_path / "b" / name).is_file()


def test_bench_refuses_an_annealed_stage_that_would_start_after_the_budget(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from workers.rl import bench

    with pytest.raises(SystemExit) as exit_info:
        bench.main(["--preset", "two-stage-annealed", "--minutes", "10", "--switch-by", "12",
                    "--out", str(tmp_path / "b")])  # fmt: skip
    assert exit_info.value.code == 2
    assert "--switch-by (12) must be less than --minutes (10)" in capsys.readouterr().err
    assert not (tmp_path / "b").exists()


def test_cli_init_policy_starts_a_new_run_from_the_weights(trained: Path, tmp_path: Path) -> None:
    """A fine-tune: the new run's first policy is the given checkpoint's, its steps start at 0,
    and --minutes stops it early."""
    import torch

    from workers.rl.checkpoint import load_checkpoint

    src = trained / "checkpoints" / "last.pt"
    out = tmp_path / "finetune"
    rc = main([
        "train", "--init-policy", str(src), "--reference", str(trained.parent / "ref.npz"),
        "--steps", "100000", "--minutes", "0.001", "--num-envs", "8",
        "--set", "hidden_sizes=[64,64]", "--set", "batch_size=512", "--set", "learning_rate=0",
        "--out", str(out), "--no-progress",
    ])  # fmt: skip
    assert rc == 0
    rows = [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines()]
    assert rows[0]["update"] == 1 and rows[-1]["global_step"] < 100_000  # the time budget
    before, after = load_checkpoint(src)["model"], load_checkpoint(out / "checkpoints/last.pt")
    for key, tensor in before.items():  # learning rate 0: still the source's weights
        assert torch.equal(tensor, after["model"][key]), key


def test_cli_init_policy_refuses_a_policy_of_another_shape(
    trained: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc = main([
        "train", "--init-policy", str(trained / "checkpoints" / "last.pt"),
        "--reference", str(trained.parent / "ref.npz"), "--steps", "512", "--num-envs", "8",
        "--set", "hidden_sizes=[32,32]", "--out", str(tmp_path / "x"), "--no-progress",
    ])  # fmt: skip
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert "does not fit" in err and "hidden_sizes" in err and len(err.splitlines()) == 1
