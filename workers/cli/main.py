"""The `drivelab` command: one CLI for the whole project.

Every module in `workers/cli/` (except this one) contributes subcommands through a
`register(subparsers)` function. Modules import their heavy dependencies (torch, the
simulator, the database) inside the command handlers, so `drivelab --help` stays fast and
`drivelab serve` never loads torch.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

import workers.cli as cli_pkg


class CLIError(Exception):
    """A user mistake: printed as one line with the fix, exit status 2, no traceback."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="drivelab",
        description="Human-like driving policies: simulator, demos, GP fits, PPO, service.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for info in sorted(pkgutil.iter_modules(cli_pkg.__path__), key=lambda m: m.name):
        if info.name == "main" or info.name.startswith("_"):
            continue
        module = importlib.import_module(f"workers.cli.{info.name}")
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        result = args.func(args)
    except CLIError as exc:
        print(f"drivelab {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:
        # Library code raises ValueError with a message that names the fix.
        print(f"drivelab {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    return int(result or 0)


if __name__ == "__main__":
    sys.exit(main())
