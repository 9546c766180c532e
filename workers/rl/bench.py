"""The benchmark: train with the stochastic reward on the `paper` track from scratch and
report, against wall-clock time and env steps, how well the agent drives and how human-like.

    python -m workers.rl.bench --minutes 60 --out out/bench

Every `--eval-every` minutes of training the deterministic policy drives `--eval-rounds`
rounds from the start line (the learning curve), and a validation drive of as many
stochastic rounds with another sampling seed picks the best checkpoint (the evaluation does
not count as training time). At the end it drives `--rounds` (7) rounds deterministically
and stochastically, ranks both among the reference drivers (`workers/pipeline/scorecard.py`:
scorecard.json/.txt/.png), writes learning_curve.png, comparison_{deterministic,stochastic}.png,
bench.json, agent.pt (the final policy, with the command, seed and commit) and best_agent.pt
(the best validated policy), and prints as its last line one JSON object with `minutes`,
`env_steps`, `rounds_completed`, `collisions`, `D_in_band`, `V_in_band`, `speed_bias_kmh`
(the final deterministic evaluation against the checkpoint's band), the scorecard's
`D_in_band_hetero`, `V_in_band_hetero`, `D_var_ratio_median`, `V_var_ratio_median`,
`c2st_accuracy`, `scorecard_rank`, `validated` (the same keys for the best validated policy,
best_agent.pt, which takes the same 7-round test and scorecard: scorecard_validated.*) and
`seeds` (one such object per seed). `--seeds N` trains N seeds one after the other
(out/seed-K/ each) and adds `mean` and `range` over them (`validated_mean`,
`validated_range` for the validated policies).

Presets: `paper` and `paper-bf16` train with the paper's reward, `drivelab` (the default)
with the drivelab reward and a KL limit, `two-stage` with the paper's reward until a
validation drive completes its rounds without a collision (at the latest after
`--switch-by` minutes) and then with the drivelab reward, Adam 1e-4 and a KL limit of 0.02
(`stage_switch` in bench.json says when and why); `two-stage-shaped` the same with the
speed-shaping term in the second stage (reward preset `shaped`); `two-stage-annealed` the
same as `two-stage-shaped` with the second stage's step size decaying linearly to 0 at the
end of `--minutes` (the speed drifted in the second stage: README, Learning).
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
    # log-probs and losses in fp32); its speed-up is in the README (Learning).
    "paper-bf16": {"bf16_autocast": True},
    # drivelab's default: the paper's learner in fp32, the drivelab reward (the paper's + the
    # speed-cap term, workers/rewards/config.py) and a KL limit of 0.02 per update (CleanRL's
    # target_kl). fp32: bf16 autocast is slower on CPUs without native bf16 (`drivelab bench
    # update`; README, Learning).
    "drivelab": {"target_kl": 0.02},
    # The paper's learner and reward until a validation drive completes its rounds without a
    # collision (or --switch-by minutes), then the drivelab reward with the fine-tune's
    # settings (workers/rl/stages.py; README, Learning).
    "two-stage": {},
    # The same, with the speed-shaping term in the second stage (reward preset `shaped`).
    "two-stage-shaped": {},
    # The same, the second stage's step size decaying linearly from the switch to 0 at the
    # end of the budget.
    "two-stage-annealed": {},
}
# The reward preset (workers.rewards.config) each bench preset trains with (first stage).
REWARD_PRESETS = {"paper": "paper", "paper-bf16": "paper", "drivelab": "drivelab",
                  "two-stage": "paper", "two-stage-shaped": "paper",
                  "two-stage-annealed": "paper"}  # fmt: skip
# The second stage of a preset, if it has one: the reward preset and the step settings.
SECOND_STAGES: dict[str, tuple[str, dict[str, Any]]] = {
    "two-stage": ("drivelab", {"learning_rate": 1e-4, "target_kl": 0.02}),
    "two-stage-shaped": ("shaped", {"learning_rate": 1e-4, "target_kl": 0.02}),
    "two-stage-annealed": ("shaped", {"learning_rate": 1e-4, "target_kl": 0.02}),
}
# Presets whose second stage decays its step size to 0 at the end of --minutes.
DECAY_TO_BUDGET = frozenset({"two-stage-annealed"})
VALIDATION_SEED = 1000  # validation drives sample with this seed; the final test uses 0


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
    ap.add_argument("--preset", choices=sorted(PRESETS), default="drivelab")
    ap.add_argument("--seeds", type=int, default=1,
                    help="train seeds --seed .. --seed + N - 1 one after the other")  # fmt: skip
    ap.add_argument("--reward", choices=("deterministic", "stochastic"), default="stochastic")
    ap.add_argument("--eval-every", type=float, default=10.0, help="minutes between evaluations")
    ap.add_argument("--eval-rounds", type=int, default=2)
    ap.add_argument("--switch-by", type=float, default=15.0,
                    help="two-stage: minutes of training after which the second stage "
                         "starts even if no validation drive passed")  # fmt: skip
    ap.add_argument("--rounds", type=int, default=7, help="rounds of the final evaluation")
    ap.add_argument(
        "--no-scorecard", action="store_true", help="skip the scorecard (references: minutes once)"
    )
    ap.add_argument("--reference", type=Path, default=None, help="HumanReference .npz or folder")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a TrainConfig field (JSON value)",
    )
    ap.add_argument("--second-reward", default=None, metavar="PRESET",
                    help="two-stage presets: the second stage's reward preset instead of the "
                         "bench preset's (workers/rewards/config.py: paper, drivelab, shaped, "
                         "banded)")  # fmt: skip
    ap.add_argument("--resume", type=Path, default=None)
    args = ap.parse_args(argv)
    if args.second_reward is not None:
        from workers.rewards.config import PRESETS as REWARD_PRESET_NAMES

        if args.preset not in SECOND_STAGES:
            ap.error(f"--second-reward needs a two-stage preset, not {args.preset!r}")
        if args.second_reward not in REWARD_PRESET_NAMES:
            ap.error(f"--second-reward: choose one of {', '.join(REWARD_PRESET_NAMES)}")
    if args.seeds < 1:
        ap.error("--seeds must be at least 1")
    if args.preset in DECAY_TO_BUDGET and args.switch_by >= args.minutes:
        ap.error(
            f"--switch-by ({args.switch_by:g}) must be less than --minutes ({args.minutes:g}): "
            "the second stage's step size decays to 0 at the end"
        )
    command = shlex.join(["python", "-m", "workers.rl.bench", *(argv or sys.argv[1:])])
    seeds = [args.seed + k for k in range(args.seeds)]
    per_seed = []
    for seed in seeds:
        out = args.out if args.seeds == 1 else args.out / f"seed-{seed}"
        per_seed.append(run_seed(args, seed, out, command))
    result = {**per_seed[0], "seeds": per_seed}
    if args.seeds > 1:
        result = {"seeds": per_seed, **_across_seeds(per_seed)}
        (args.out / "bench_seeds.json").write_text(json.dumps(result, indent=2))
    print(json.dumps(result))
    return 0


SEED_KEYS = ("minutes", "env_steps", "rounds_completed", "collisions", "D_in_band",
             "V_in_band", "speed_bias_kmh", "D_in_band_hetero", "V_in_band_hetero",
             "D_var_ratio_median", "V_var_ratio_median", "c2st_accuracy")  # fmt: skip


def _across_seeds(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Mean and range over the seeds of every numeric key, of the final policies and of the
    best validated ones (`validated_mean`, `validated_range`)."""
    out: dict[str, Any] = {}
    for prefix, seeds in (("", rows), ("validated_", [r.get("validated", {}) for r in rows])):
        mean, span = out.setdefault(f"{prefix}mean", {}), out.setdefault(f"{prefix}range", {})
        for k in SEED_KEYS:
            vals = [r[k] for r in seeds if isinstance(r.get(k), (int, float))]
            if vals:
                mean[k] = sum(vals) / len(vals)
                span[k] = [min(vals), max(vals)]
    return out


def best_point(points: list[dict[str, Any]]) -> dict[str, Any]:
    """The best validated evaluation point: no collision, most rounds, most D and V in band
    (of the validation drive, not the test)."""

    def validated(p: dict[str, Any]) -> tuple[bool, int, float]:
        v = p["validation"]
        return v["collisions"] == 0, v["rounds_completed"], v["D_in_band"] + v["V_in_band"]

    return max(points, key=validated)


def second_stage(args: argparse.Namespace) -> Any:
    """The `StageSwitch` of a two-stage preset (its reward preset, or `--second-reward`'s),
    or None."""
    from workers.rl.stages import Stage, StageSwitch

    if args.preset not in SECOND_STAGES:
        return None
    reward_preset, changes = SECOND_STAGES[args.preset]
    if args.preset in DECAY_TO_BUDGET:
        changes = {**changes, "lr_decay_end_minutes": args.minutes}
    stage = Stage(args.second_reward or reward_preset, changes)
    return StageSwitch(stage, by_minutes=args.switch_by)


def run_seed(args: argparse.Namespace, seed: int, out: Path, command: str) -> dict[str, Any]:
    """Train one seed for args.minutes, evaluate, score; returns its JSON-line object."""
    from workers.pipeline.evaluation import evaluate_policy, policy_env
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
        "seed": seed,
        "total_steps": 10**9,  # the time budget ends the run
        "reward": RewardConfig.from_preset(REWARD_PRESETS[args.preset], args.reward),
        "reference_path": str(args.reference) if args.reference else None,
        **parse_sets(args.set),
    }
    config = TrainConfig.from_dict(values)
    out.mkdir(parents=True, exist_ok=True)
    meta = {"command": command, "seed": str(seed), "commit": _git_commit(),
            "preset": args.preset}  # fmt: skip
    trainer = setup_training(config, out, meta=meta)
    if args.resume is not None:
        trainer.load(args.resume)
    band = trainer.human_band
    eval_env = policy_env(config, band, config.track, config.layout, config.layout_seed,
                          args.eval_rounds)  # fmt: skip
    returns: list[float] = []
    switch = second_stage(args)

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
        # Validation (not the test): 2 stochastic rounds sampled with another seed. The
        # best validated policy (no collision, most rounds, most D and V in band) ships as
        # best_agent.pt: PPO can lose a good policy later.
        val = evaluate_policy(trainer.policy, eval_env, band, args.eval_rounds, "stochastic",
                              seed=VALIDATION_SEED, fit_gp=False)  # fmt: skip
        trainer.policy.train()
        point["validation"] = {k: v for k, v in val.summary().items() if k != "end_reasons"}
        point["stage"] = trainer.stage
        if switch is not None:  # the next stage starts once the learner drives
            switch.offer(trainer, val.collisions == 0 and val.rounds_completed >= args.eval_rounds)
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
    stages = [switch] if switch is not None else []
    trainer.run(callbacks=[FunctionCallback(on_update=on_update), *stages, evaluations,
                           TimeBudget(args.minutes)])  # fmt: skip
    points = evaluations.points
    if points[-1]["env_steps"] != trainer.global_step:
        evaluations.run_now(trainer)  # the policy at the end of the budget
    ckpt = trainer.save()

    learning_curve_png(points, out / "learning_curve.png",
                       title=f"PPO-MDN, {args.reward} reward, preset {args.preset}",
                       metrics_rows=read_metrics(out / "metrics.jsonl"),
                       marks={"second stage": switch.switched["minutes"]}
                       if switch is not None and switch.switched else None)  # fmt: skip
    env = policy_env(config, band, config.track, config.layout, config.layout_seed, args.rounds)

    def test_drives(
        policy: Any, validated: bool
    ) -> tuple[dict[str, Any], dict[str, Any], list[dict[str, Any]] | None]:
        """The test: `args.rounds` rounds in both modes. The summary per mode, the scores (the
        deterministic drive's, then the scorecard's) and the scorecard's rows; files named
        scorecard[_validated].*, the comparison figures for the final policy only."""
        final: dict[str, Any] = {}
        results: dict[str, Any] = {}
        for mode in ("deterministic", "stochastic"):
            res = evaluate_policy(policy, env, band, args.rounds, mode, seed=0)  # type: ignore[arg-type]
            if not validated:
                comparison_png(res, band, out / f"comparison_{mode}.png", title=f"agent ({mode})")
            final[mode] = res.summary()
            results[mode] = res
        det = final["deterministic"]
        scores: dict[str, Any] = {k: det[k] for k in ("rounds_completed", "collisions",
                                  "D_in_band", "V_in_band", "speed_bias_kmh")}  # fmt: skip
        if args.no_scorecard:
            return final, scores, None
        from workers.pipeline.scorecard import evaluation_scorecard, scorecard_png, table

        label = f"agent seed {seed}" + (" validated" if validated else "")
        flat, rows = evaluation_scorecard(
            [(f"{label} (deterministic)", results["deterministic"]),
             (f"{label} (stochastic)", results["stochastic"])],
            config.track, config.layout, config.layout_seed, config.expert_seed,
        )  # fmt: skip
        scores.update(flat)
        scores["scorecard_rank"] = next(r["rank"] for r in rows if r["kind"] == "agent")
        name = "scorecard_validated" if validated else "scorecard"
        (out / f"{name}.json").write_text(json.dumps(rows, indent=2))
        (out / f"{name}.txt").write_text(table(rows) + "\n")
        title = f"bench seed {seed}" + (", best validated" if validated else "")
        scorecard_png(rows, out / f"{name}.png", title=title)
        return final, scores, rows

    final, scores, report_rows = test_drives(trainer.policy, validated=False)
    agent = export_policy(ckpt, out / "agent.pt", meta)

    best = best_point(points)
    best_agent = export_policy(best["checkpoint"], out / "best_agent.pt",
                               {**meta, "evaluated_at_minutes": str(best["minutes"])})  # fmt: skip
    # The best validated policy takes the same test (README: the end of a run can be worse).
    if best is points[-1]:
        best_scores, best_rows = scores, report_rows
    else:
        from workers.rl.checkpoint import load_policy

        _, best_scores, best_rows = test_drives(load_policy(best_agent)[0], validated=True)
    result = {"minutes": round(trainer.elapsed_s / 60.0, 2), "env_steps": trainer.global_step,
              **scores}  # fmt: skip
    result["validated"] = {"minutes": best["minutes"], "env_steps": best["env_steps"],
                           **best_scores}  # fmt: skip
    report = {**result, "final": final, "curve": points, "agent": str(agent),
              "best_agent": str(best_agent), "best_point": best, "meta": meta,
              "scorecard": report_rows, "scorecard_validated": best_rows,
              "stage_switch": switch.switched if switch is not None else None}  # fmt: skip
    (out / "bench.json").write_text(json.dumps(report, indent=2))
    return {"seed": seed, "driver": f"agent seed {seed} (deterministic)", "kind": "agent",
            **result}  # fmt: skip


if __name__ == "__main__":
    sys.exit(main())
