"""`drivelab train`: train a PPO-MDN agent on the simulator with the paper's reward.

The training flags are generated from `TrainConfig` (workers/cli/_flags.py): every field is
a flag with its comment as the help line, so a new field is a new flag.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from workers.cli._flags import (
    LAYOUT_CHOICES,
    MODES,
    TRACK_CHOICES,
    add_config_flags,
    building_for,
    given_values,
)

ALIASES = {"total_steps": "--steps", "reference_path": "--reference"}  # short names kept


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "train",
        help="train a PPO agent with the mixture-density policy (paper, Methods E-F)",
        description=(
            "Train with the paper's settings (PPO + GAE, 3-Gaussian MDN policy, dynamic "
            "batch size, reference state initialisation). Writes metrics.jsonl (one line per "
            "update), checkpoints/last.pt and summary.json to the output folder. A resumed "
            "run keeps its checkpoint's settings except the flags given."
        ),
    )
    p.add_argument(
        "--mode",
        choices=MODES,
        default=None,
        help="the reward: the human GP means (deterministic) or one of its sample paths per "
        "episode (stochastic; the default)",
    )
    p.add_argument("--out", type=Path, default=Path("out/train"), help="output folder")
    p.add_argument("--resume", type=Path, default=None, help="checkpoint to continue from")
    p.add_argument(
        "--init-policy",
        type=Path,
        default=None,
        metavar="CHECKPOINT",
        help="start a new run from this checkpoint's policy weights (a fine-tune; e.g. "
        "workers/rl/pretrained/agent.pt, which cannot be resumed); optimiser and steps afresh",
    )
    p.add_argument(
        "--minutes",
        type=float,
        default=None,
        help="stop once the run has trained this many minutes in all (evaluation not "
        "counted; a resumed run counts its checkpoint's minutes), or at --steps",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="any TrainConfig field, VALUE as JSON (e.g. --set 'reward={\"weights\": {...}}')",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print one JSON object (the summary)")
    p.set_defaults(func=handle, config_fields=[])
    if not building_for("train"):
        return  # TrainConfig imports the reward and the simulator: only for `train` itself
    from workers.rl.config import TrainConfig

    names = add_config_flags(
        p, TrainConfig, skip=("reward",),
        choices={"track": TRACK_CHOICES, "layout": LAYOUT_CHOICES},
    )  # fmt: skip
    for action in p._actions:  # the short names, as aliases of the generated flags
        name = action.dest.removeprefix("cfg_")
        if name in ALIASES:
            action.option_strings.append(ALIASES[name])
            p._option_string_actions[ALIASES[name]] = action
    p.set_defaults(func=handle, config_fields=names)


def config_from_args(args: argparse.Namespace, resumed: dict[str, Any] | None = None) -> Any:
    """The run's TrainConfig: the --resume checkpoint's (`resumed`, its loaded state, or
    read here), then the given flags."""
    from workers.rewards.config import RewardConfig
    from workers.rl.config import TrainConfig, parse_sets

    values: dict[str, Any] = {}
    if args.resume is not None:
        if resumed is None:
            from workers.rl.checkpoint import load_checkpoint

            resumed = load_checkpoint(args.resume)
        values = dict(resumed["config"])
    values.update(given_values(args, args.config_fields))
    if "reference_path" in values and values["reference_path"] is not None:
        values["reference_path"] = str(values["reference_path"])
    if args.mode is not None or "reward" not in values:
        reward = values.get("reward")
        if isinstance(reward, dict):
            reward = RewardConfig.from_dict(reward)
        base = reward or RewardConfig()
        values["reward"] = RewardConfig.from_dict({**base.to_dict(), "mode": args.mode or
                                                   TrainConfig().reward.mode})  # fmt: skip
    values.update(parse_sets(args.set))
    return TrainConfig.from_dict(values)


def handle(args: argparse.Namespace) -> int:
    import shlex
    import sys

    from tqdm import tqdm

    from workers.errors import UserError
    from workers.pipeline.training import train
    from workers.rl.callbacks import FunctionCallback, TimeBudget

    resumed = None
    if args.resume is not None:
        from workers.rl.checkpoint import load_checkpoint

        resumed = load_checkpoint(args.resume)
    config = config_from_args(args, resumed)
    if args.minutes is not None:
        if args.minutes <= 0:
            raise UserError("--minutes must be positive, e.g. --minutes 30")
        done_min = float(resumed.get("elapsed_s", 0.0)) / 60.0 if resumed is not None else 0.0
        if done_min >= args.minutes:
            raise UserError(
                f"{args.resume} has already trained {done_min:.1f} min, so --minutes "
                f"{args.minutes:g} leaves nothing to do: the budget counts the checkpoint's "
                f"time; give more, e.g. --minutes {done_min + 30:.0f}"
            )
    meta = {"command": shlex.join(["drivelab", *sys.argv[1:]]), "seed": str(config.seed)}
    bar = None if args.no_progress else tqdm(total=config.total_steps, unit="step", smoothing=0.1)

    def on_update(trainer: Any, row: dict[str, Any]) -> None:
        if bar is None:
            return
        bar.update(trainer.global_step - bar.n)
        ret = row.get("charts/episodic_return")
        bar.set_postfix(
            ret="-" if ret is None or ret != ret else f"{ret:.0f}",
            rounds=f"{row.get('charts/rounds_completed') or 0:.2f}",
            B=row["charts/next_batch_size"],
            sps=f"{row['charts/SPS']:.0f}",
            refresh=False,
        )

    callbacks: list[Any] = [FunctionCallback(on_update=on_update)]
    if args.minutes is not None:
        callbacks.append(TimeBudget(args.minutes))
    try:
        summary = train(config, args.out, callbacks=callbacks, resume=args.resume, meta=meta,
                        init_policy=args.init_policy)  # fmt: skip
    finally:
        if bar is not None:
            bar.close()
    short = {k: summary[k] for k in ("global_step", "updates", "minutes", "checkpoint")}
    if args.json:
        print(json.dumps(short))
    else:
        print(f"trained {short['global_step']} steps in {short['updates']} updates "
              f"({short['minutes']:.1f} min); checkpoint {short['checkpoint']}")  # fmt: skip
    return 0
