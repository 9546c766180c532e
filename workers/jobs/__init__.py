"""Job kinds: one module per kind, each with `KIND`, `Params` and `run(params, ctx)`.

`load_kinds()` finds every module of this package (plus the modules named in the
`DRIVELAB_JOB_MODULES` environment variable, comma-separated, for plugins) that defines a
`KIND`. Kind modules import their heavy dependencies inside `run`, so loading the registry
is cheap and never pulls in torch.
"""

from __future__ import annotations

import importlib
import os
import pkgutil
from dataclasses import dataclass
from typing import Any, Protocol

from pydantic import BaseModel


class JobFunction(Protocol):
    def __call__(self, params: Any, ctx: Any) -> dict[str, Any] | None: ...


@dataclass(frozen=True)
class JobKind:
    kind: str
    params: type[BaseModel]
    run: JobFunction
    module: str


def _from_module(name: str) -> JobKind | None:
    module = importlib.import_module(name)
    kind = getattr(module, "KIND", None)
    if kind is None:
        return None
    return JobKind(kind=kind, params=module.Params, run=module.run, module=name)


def load_kinds() -> dict[str, JobKind]:
    names = [
        f"{__name__}.{info.name}"
        for info in pkgutil.iter_modules(__path__)
        if not info.name.startswith("_") and info.name != "params"
    ]
    extra = os.environ.get("DRIVELAB_JOB_MODULES", "")
    names += [n.strip() for n in extra.split(",") if n.strip()]
    kinds: dict[str, JobKind] = {}
    for name in names:
        jk = _from_module(name)
        if jk is None:
            continue
        if jk.kind in kinds:
            raise RuntimeError(
                f"job kind {jk.kind!r} defined twice: {kinds[jk.kind].module}, {name}"
            )
        kinds[jk.kind] = jk
    return kinds
