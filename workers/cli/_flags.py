"""Command-line flags generated from a config dataclass (as tyro does for CleanRL's Args).

Every scalar field `name: T = default  # comment` becomes `--name` (underscores as
hyphens) with T's parser, the comment as its help line and the default shown. Booleans get
`--name/--no-name`, Literals list their choices, tuples take several values, lists of
strings or numbers one comma-separated value (`--layout-pool paper17,gaussian`). The parsed
value is None unless the flag was given, so a resumed run keeps its checkpoint's settings.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import textwrap
import types
import typing
from collections.abc import Iterable
from typing import Any

DEST_PREFIX = "cfg_"  # namespace attributes of generated flags: cfg_<field>
COMMAND: str | None = None  # the command being parsed; None: build every command whole


def building_for(command: str) -> bool:
    """Whether `command`'s costly flags are wanted now (its own call, or a full parser)."""
    return COMMAND is None or command == COMMAND


def field_comments(cls: type) -> dict[str, str]:
    """The trailing `# comment` of each field in the class body (the field's help)."""
    source = textwrap.dedent(inspect.getsource(cls))
    lines = source.splitlines()
    out: dict[str, str] = {}
    for node in ast.parse(source).body[0].body:  # type: ignore[attr-defined]
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            line = lines[node.end_lineno - 1]  # type: ignore[operator]
            if "#" in line:
                out[node.target.id] = line.split("#", 1)[1].strip()
    return out


def _scalar(tp: Any) -> tuple[Any, bool]:
    """(the type without None, whether None is allowed)."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1:
            return args[0], True
    return tp, False


def _none_or(parse: Any) -> Any:
    def convert(text: str) -> Any:
        return None if text.lower() == "none" else parse(text)

    convert.__name__ = getattr(parse, "__name__", "value")
    return convert


def _comma_list(text: str) -> list[str]:
    """`a,b,c` -> ["a", "b", "c"] (blank items dropped; the config checks the names)."""
    return [item.strip() for item in text.split(",") if item.strip()]


_comma_list.__name__ = "list"


def _comma_floats(text: str) -> list[float]:
    """`1,3,1` -> [1.0, 3.0, 1.0]."""
    try:
        return [float(item) for item in _comma_list(text)]
    except ValueError:
        msg = f"{text!r} is not comma-separated numbers, e.g. 1,3,1"
        raise argparse.ArgumentTypeError(msg) from None


_comma_floats.__name__ = "numbers"


def add_config_flags(
    parser: argparse.ArgumentParser,
    cls: type,
    *,
    skip: Iterable[str] = (),
    choices: dict[str, Any] | None = None,
) -> list[str]:
    """Add a flag per supported field of dataclass `cls`; returns the field names added.
    Fields of other types (nested configs) are left to `--set`."""
    hints = typing.get_type_hints(cls)
    comments = field_comments(cls)
    skipped = set(skip)
    choices = choices or {}
    added: list[str] = []
    group = parser.add_argument_group(f"{cls.__name__} fields (default: the value shown)")
    for f in dataclasses.fields(cls):
        if f.name in skipped:
            continue
        tp, optional = _scalar(hints[f.name])
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc]
        flag = "--" + f.name.replace("_", "-")
        help_text = comments.get(f.name) or f"{cls.__name__}.{f.name}"
        kw: dict[str, Any] = {"dest": DEST_PREFIX + f.name, "default": None}
        origin = typing.get_origin(tp)
        if tp is bool:
            kw["action"] = argparse.BooleanOptionalAction
            kw["help"] = f"{help_text} (default: {'on' if default else 'off'})"
        elif tp in (int, float, str):
            kw["type"] = _none_or(tp) if optional else tp
            kw["metavar"] = tp.__name__.upper()
            kw["help"] = f"{help_text} (default: {default})"
        elif origin is typing.Literal:
            kw["choices"] = list(typing.get_args(tp))
            kw["help"] = f"{help_text} (default: {default})"
        elif origin is tuple:
            args = typing.get_args(tp)
            item = args[0]
            if item not in (int, float):
                continue
            kw["type"] = item
            kw["nargs"] = "+" if len(args) == 2 and args[1] is Ellipsis else len(args)
            kw["metavar"] = item.__name__.upper()
            kw["help"] = f"{help_text} (default: {' '.join(str(v) for v in default)})"
        elif origin is list and typing.get_args(tp) == (str,):
            kw["type"] = _none_or(_comma_list) if optional else _comma_list
            kw["metavar"] = "A,B,..."
            shown = "none" if default is None else ",".join(default)
            kw["help"] = f"{help_text} (comma-separated; default: {shown})"
        elif origin is list and typing.get_args(tp) == (float,):
            kw["type"] = _none_or(_comma_floats) if optional else _comma_floats
            kw["metavar"] = "X,Y,..."
            shown = "none" if default is None else ",".join(str(v) for v in default)
            kw["help"] = f"{help_text} (comma-separated; default: {shown})"
        else:
            continue
        if f.name in choices:
            kw["choices"] = choices[f.name]
            kw.pop("metavar", None)
            kw["help"] = f"{kw['help']}; one of %(choices)s"
        if optional and "choices" not in kw and kw.get("type") is not None:
            kw["help"] += "; 'none' for none"
        group.add_argument(flag, **kw)
        added.append(f.name)
    return added


def given_values(args: argparse.Namespace, names: Iterable[str]) -> dict[str, Any]:
    """The generated flags that were given on the command line, by field name."""
    out: dict[str, Any] = {}
    for name in names:
        value = getattr(args, DEST_PREFIX + name, None)
        if value is not None:
            # nargs flags give lists for tuple fields (a list field's config takes a tuple too)
            out[name] = tuple(value) if isinstance(value, list) else value
    return out


class LazyChoices:
    """Choices read from a registry on first use, so that building the parser (every
    `drivelab` call) does not import the simulator."""

    def __init__(self, load: Any) -> None:
        self._load = load
        self._names: tuple[str, ...] | None = None

    def _get(self) -> tuple[str, ...]:
        if self._names is None:
            self._names = tuple(sorted(self._load()))
        return self._names

    def __contains__(self, item: object) -> bool:
        return item in self._get()

    def __iter__(self) -> Any:
        return iter(self._get())

    def __len__(self) -> int:
        return len(self._get())


def _tracks() -> tuple[str, ...]:
    from workers.sim.tracks import TRACKS

    return TRACKS


def _layouts() -> tuple[str, ...]:
    from workers.sim.layouts import LAYOUTS

    return LAYOUTS


TRACK_CHOICES = LazyChoices(_tracks)
LAYOUT_CHOICES = LazyChoices(_layouts)
MODES = ("deterministic", "stochastic")


def add_place_flags(parser: argparse.ArgumentParser, default: str = "paper, paper17") -> None:
    """--track, --layout, --layout-seed, with their choices listed. The values are None
    unless given: the callee (or the checkpoint, the run) keeps its own default, which
    `default` names for the help."""
    parser.add_argument(
        "--track",
        choices=TRACK_CHOICES,
        default=None,
        help=f"the road, one of %(choices)s (default: {default.split(', ')[0]})",
    )
    parser.add_argument(
        "--layout",
        choices=LAYOUT_CHOICES,
        default=None,
        help=f"the obstacle layout, one of %(choices)s (default: {default.split(', ')[-1]})",
    )
    parser.add_argument(
        "--layout-seed",
        type=int,
        default=None,
        help="seed of a generated (seeded) layout",
    )


def place_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """track, layout, layout_seed as given (absent when not given)."""
    names = ("track", "layout", "layout_seed")
    return {k: getattr(args, k) for k in names if getattr(args, k, None) is not None}
