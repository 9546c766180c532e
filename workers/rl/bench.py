"""The benchmark: train with the stochastic reward on the `paper` track from scratch and
report, against wall-clock time and env steps, how well the agent drives and how human-like.

    python -m workers.rl.bench --minutes 60 --out out/bench

Every `--eval-every` minutes of training the deterministic policy drives `--eval-rounds`
rounds from the start line (the evaluation does not count as training time). At the end it
drives `--rounds` rounds deterministically and stochastically, writes learning_curve.png,
comparison_{deterministic,stochastic}.png, bench.json, agent.pt (the final policy, with the
command, seed and commit) and best_agent.pt (the best evaluated policy), and prints as its
last line one JSON object with `minutes`, `env_steps`, `rounds_completed`, `collisions`,
`D_in_band`, `V_in_band`, `speed_bias_kmh` (those of the final deterministic evaluation).
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any

PRESETS: dict[str, dict[str, Any]] = {
    # The paper's learner (Appendix table as settled in DESIGN.md), 16 cars in parallel.
    "paper": {},
    # The same algorithm and hyperparameters with the update's MLP trunks in bf16 (heads,
    # log-probs and losses in fp32): ~1.35x faster updates measured on this machine.
    "paper-bf16": {"bf16_autocast": True},
}


def _git_commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                              check=True).stdout.strip()  # fmt: skip
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m workers.rl.bench", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    ap.add_argument("--minutes", type=float, default=60.0, help="training wall-clock budget")
    ap.add_argument("--out", type=Path, default=Path("out/bench"))
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--preset", choices=sorted(PRESETS), default="paper")
    ap.add_argument("--reward", choices=("deterministic", "stochastic"), default="stochastic")
    ap.add_argument("--eval-every", type=float, default=10.0, help="minutes between evaluations")
    ap.add_argument("--eval-rounds", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=2, help="rounds of the final evaluation")
    ap.add_argument("--reference", type=Path, default=None, help="HumanReference .npz or folder")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a TrainConfig field (JSON value)",
    )
    ap.add_argument("--resume", type=Path, default=None)
    args = ap.parse_args(argv)

    from workers.pipeline.evaluation import evaluate_policy, evaluation_env
    from workers.pipeline.plots import comparison_png
    from workers.pipeline.training import setup_training
    from workers.rewards.config import RewardConfig
    from workers.rl.callbacks import EvalCallback, FunctionCallback, TimeBudget
    from workers.rl.checkpoint import export_policy
    from workers.rl.config import TrainConfig, parse_sets
    from workers.rl.metrics import read_metrics
    from workers.rl.plots import learning_curve_png

    values: dict[str, Any] = {
        **PRESETS[args.preset],
        "seed": args.seed,
        "total_steps": 10**9,  # the time budget ends the run
        "reward": RewardConfig(mode=args.reward),
        "reference_path": str(args.reference) if args.reference else None,
        **parse_sets(args.set),
    }
    config = TrainConfig.from_dict(values)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    command = shlex.join(["python", "-m", "workers.rl.bench", *(argv or sys.argv[1:])])
    meta = {"command": command, "seed": str(args.seed), "commit": _git_commit(),
            "preset": args.preset}  # fmt: skip
    trainer = setup_training(config, out, meta=meta)
    if args.resume is not None:
        trainer.load(args.resume)
    band = trainer.human_band
    eval_env = evaluation_env(config.track, config.layout, config.layout_seed, args.eval_rounds)
    returns: list[float] = []

    def evaluate_point(trainer: Any) -> dict[str, Any]:
        res = evaluate_policy(trainer.policy, eval_env, band, args.eval_rounds, "deterministic",
                              seed=0, fit_gp=False)  # fmt: skip
        recent = [r for r in returns[-20:] if r == r]
        index = len(evaluations.points)
        point = {
            "minutes": round(trainer.elapsed_s / 60.0, 2),
            "env_steps": trainer.global_step,
            "train_return": sum(recent) / len(recent) if recent else None,
            **{k: v for k, v in res.summary().items() if k != "end_reasons"},
            "end_reasons": res.end_reasons,
        }
        # Keep the policy of every evaluation: PPO can lose a good policy later, and the
        # best evaluated one (no collision, most rounds, most D in band) is what ships.
        point["checkpoint"] = str(trainer.save(out / "checkpoints" / f"eval-{index:02d}.pt"))
        with (out / "curve.jsonl").open("a") as f:
            f.write(json.dumps(point) + "\n")
        print(json.dumps(point), flush=True)
        return point

    def on_update(_trainer: Any, row: dict[str, Any]) -> None:
        ret = row.get("charts/episodic_return")
        if ret is not None:
            returns.append(float(ret))

    evaluations = EvalCallback(evaluate_point, every_minutes=args.eval_every)
    evaluations.run_now(trainer)  # the untrained (or resumed) policy: the curve's first point
    trainer.run(callbacks=[FunctionCallback(on_update=on_update), evaluations,
                           TimeBudget(args.minutes)])  # fmt: skip
    points = evaluations.points
    if points[-1]["env_steps"] != trainer.global_step:
        evaluations.run_now(trainer)  # the policy at the end of the budget
    ckpt = trainer.save()

    learning_curve_png(points, out / "learning_curve.png",
                       title=f"PPO-MDN, {args.reward} reward, preset {args.preset}",
                       metrics_rows=read_metrics(out / "metrics.jsonl"))  # fmt: skip
    final: dict[str, Any] = {}
    env = evaluation_env(config.track, config.layout, config.layout_seed, args.rounds)
    for mode in ("deterministic", "stochastic"):
        res = evaluate_policy(trainer.policy, env, band, args.rounds, mode, seed=0)  # type: ignore[arg-type]
        comparison_png(res, band, out / f"comparison_{mode}.png", title=f"agent ({mode})")
        final[mode] = res.summary()
    agent = export_policy(ckpt, out / "agent.pt", meta)
    best = max(points, key=lambda p: (p["collisions"] == 0, p["rounds_completed"], p["D_in_band"]))
    best_agent = export_policy(best["checkpoint"], out / "best_agent.pt",
                               {**meta, "evaluated_at_minutes": str(best["minutes"])})  # fmt: skip
    det = final["deterministic"]
    result = {
        "minutes": round(trainer.elapsed_s / 60.0, 2),
        "env_steps": trainer.global_step,
        "rounds_completed": det["rounds_completed"],
        "collisions": det["collisions"],
        "D_in_band": det["D_in_band"],
        "V_in_band": det["V_in_band"],
        "speed_bias_kmh": det["speed_bias_kmh"],
    }
    report = {**result, "final": final, "curve": points, "agent": str(agent),
              "best_agent": str(best_agent), "best_point": best, "meta": meta}  # fmt: skip
    (out / "bench.json").write_text(json.dumps(report, indent=2))
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
