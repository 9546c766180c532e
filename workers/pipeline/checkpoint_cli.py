"""The arguments that every measuring CLI of one checkpoint shares: the checkpoint, the
rounds to drive and `--json`, checked the same way (a usage error that names the fix)."""

from __future__ import annotations

import argparse
from pathlib import Path

DEFAULT_ROUNDS = 7  # the paper's number of rounds


def checkpoint_parser(module: str, description: str) -> argparse.ArgumentParser:
    """`python -m module CHECKPOINT [--rounds N] [--json]`; add the CLI's own options."""
    p = argparse.ArgumentParser(prog=f"python -m {module}", description=description)
    p.add_argument("checkpoint", type=Path, help="an agent.pt")
    p.add_argument("--rounds", type=int, default=DEFAULT_ROUNDS,
                   help=f"rounds to drive (default {DEFAULT_ROUNDS})")  # fmt: skip
    p.add_argument("--json", action="store_true", help="one JSON object instead of tables")
    return p


def parse_checked(
    p: argparse.ArgumentParser, argv: list[str] | None, min_rounds: int = 1, why: str = ""
) -> argparse.Namespace:
    """Parse `argv`; too few rounds or a missing checkpoint is a usage error (exit 2)."""
    args = p.parse_args(argv)
    if args.rounds < min_rounds:
        p.error(f"--rounds: at least {min_rounds}{f' ({why})' if why else ''}")
    if not args.checkpoint.is_file():
        p.error(f"no checkpoint at {args.checkpoint}")
    return args
