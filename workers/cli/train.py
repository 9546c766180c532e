"""`drivelab train`: train a PPO-MDN agent on the simulator with the paper's reward."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "train",
        help="train a PPO agent with the mixture-density policy (paper, Methods E-F)",
        description=(
            "Train with the paper's settings (PPO + GAE, 3-Gaussian MDN policy, dynamic "
            "batch size, reference state initialisation). Writes metrics.jsonl (one line per "
            "update), checkpoints/last.pt and summary.json to the output folder."
        ),
    )
    p.add_argument(
        "--reward",
        choices=("deterministic", "stochastic"),
        default=None,
        help="human GP means (deterministic) or one sample path per episode (stochastic, "
        "the default; a resumed run keeps its own)",
    )
    p.add_argument(
        "--steps",
        type=int,
        default=None,
        help="env steps in total (default 1,000,000; a resumed run: its own)",
    )
    p.add_argument("--seed", type=int, default=None, help="default 1 (a resumed run: its own)")
    p.add_argument("--out", type=Path, default=Path("out/train"), help="output folder")
    p.add_argument("--resume", type=Path, default=None, help="checkpoint to continue from")
    p.add_argument("--num-envs", type=int, default=None, help="parallel cars (default 16)")
    p.add_argument("--track", default=None)
    p.add_argument("--layout", default=None)
    p.add_argument(
        "--reference",
        type=Path,
        default=None,
        help="human reference .npz (HumanReference); default: built from the expert",
    )
    p.add_argument(
        "--policy",
        choices=("mdn", "gaussian"),
        default=None,
        help="gaussian: the single-Gaussian ablation",
    )
    p.add_argument("--fixed-batch", action="store_true", help="ablation: no dynamic batch size")
    p.add_argument(
        "--no-rsi",
        action="store_true",
        help="ablation: start at the start line, no reference state initialisation",
    )
    p.add_argument("--lr", type=float, default=None, help="Adam step size (default 3e-4)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="any TrainConfig field, VALUE as JSON (e.g. --set ent_coef=0.01)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=handle)


def parse_sets(items: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise ValueError(f"--set {item!r}: write KEY=VALUE, e.g. --set ent_coef=0.01")
        key, raw = item.split("=", 1)
        try:
            out[key.strip()] = json.loads(raw)
        except json.JSONDecodeError:
            out[key.strip()] = raw  # a bare string such as a path
    return out


def config_from_args(args: argparse.Namespace) -> Any:
    from workers.rewards.config import RewardConfig
    from workers.rl.config import TrainConfig

    values: dict[str, Any] = {"total_steps": 1_000_000, "seed": 1}
    if args.resume is not None:
        from workers.rl.checkpoint import load_checkpoint

        # A resumed run keeps the checkpoint's settings; only the options given here change.
        values = dict(load_checkpoint(args.resume)["config"])
    if args.steps is not None:
        values["total_steps"] = args.steps
    if args.seed is not None:
        values["seed"] = args.seed
    if args.reward is not None or "reward" not in values:
        values["reward"] = RewardConfig(mode=args.reward or "stochastic")
    optional = {
        "num_envs": args.num_envs, "track": args.track, "layout": args.layout,
        "policy": args.policy, "learning_rate": args.lr,
        "reference_path": str(args.reference) if args.reference else None,
    }  # fmt: skip
    values.update({k: v for k, v in optional.items() if v is not None})
    if args.fixed_batch:
        values["dynamic_batch"] = False
    if args.no_rsi:
        values["rsi"] = False
    values.update(parse_sets(args.set))
    return TrainConfig.from_dict(values)


def handle(args: argparse.Namespace) -> int:
    import shlex
    import sys

    from tqdm import tqdm

    from workers.rl.train import make_trainer, train

    config = config_from_args(args)
    meta = {"command": shlex.join(["drivelab", *sys.argv[1:]]), "seed": str(config.seed)}
    trainer = make_trainer(config, args.out, meta=meta)
    bar = None if args.no_progress else tqdm(total=config.total_steps, unit="step", smoothing=0.1)

    def progress(done: int, total: int) -> None:
        if bar is not None:
            bar.update(done - bar.n)

    def on_metrics(row: dict[str, Any]) -> None:
        if bar is not None:
            ret = row.get("charts/episodic_return")
            bar.set_postfix(
                ret="-" if ret is None or ret != ret else f"{ret:.0f}",
                rounds=f"{row.get('charts/rounds_completed') or 0:.2f}",
                B=row["charts/next_batch_size"],
                sps=f"{row['charts/SPS']:.0f}",
                refresh=False,
            )

    try:
        summary = train(config, args.out, progress=progress, on_metrics=on_metrics,
                        resume=args.resume, trainer=trainer)  # fmt: skip
    finally:
        if bar is not None:
            bar.close()
    print(json.dumps({k: summary[k] for k in ("global_step", "updates", "minutes", "checkpoint")}))
    return 0
