"""The `drivelab` command: one CLI for the whole project.

Every module in `workers/cli/` (except this one and private `_` modules) contributes
subcommands through a `register(subparsers)` function. Modules import their heavy
dependencies (torch, the simulator, the database) inside the command handlers, so
`drivelab --help` stays fast and `drivelab serve` never loads torch.

A user's mistake (`workers.errors.UserError`) is one line with the fix and exit status 2;
any other exception is a bug and shows its traceback. `--debug` shows it for both.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

import workers.cli as cli_pkg
from workers.cli import _flags
from workers.errors import UserError


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The whole parser; with `argv`, commands other than the one named there may leave
    out flags that are costly to build (`_flags.building_for`)."""
    _flags.COMMAND = next((a for a in argv if not a.startswith("-")), "") if argv else None
    parser = argparse.ArgumentParser(
        prog="drivelab",
        description="Human-like driving policies: simulator, demos, GP fits, PPO, service.",
    )
    parser.add_argument(
        "--debug",
        action="store_true",
        help="show the full traceback of an error, also of a user mistake",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for info in sorted(pkgutil.iter_modules(cli_pkg.__path__), key=lambda m: m.name):
        if info.name == "main" or info.name.startswith("_"):
            continue
        module = importlib.import_module(f"workers.cli.{info.name}")
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    try:
        result = args.func(args)
    except UserError as exc:
        if args.debug:
            raise
        print(f"drivelab {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    return int(result or 0)


if __name__ == "__main__":
    sys.exit(main())
