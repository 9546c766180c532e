"""The import contract of DESIGN.md: which folder may import what.

Checked twice: statically (every import statement in the folder's files, benchmarks
included) and at run time (importing the folder's modules in a fresh interpreter does not
load the forbidden ones).

The layers, bottom up: sim (the env API) -> human, gp, rewards -> rl (knows the env API and
the reward protocol only) -> pipeline (the glue between the stages) -> jobs (load, call the
pipeline, store) -> runner (runs jobs) -> cli and backend (entry points). A benchmark is an
entry point of its folder: `workers/rl/bench.py` imports the pipeline inside `main()`, which
the run-time check shows loads nothing when the module is imported.
"""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

FORBIDDEN = {
    "workers/sim": {"torch", "sqlalchemy", "fastapi", "sklearn", "workers.rl", "workers.gp",
                    "workers.human", "workers.rewards", "db", "backend"},
    "workers/human": {"torch", "sqlalchemy", "fastapi", "workers.rl", "db", "backend"},
    "workers/gp": {"torch", "sqlalchemy", "fastapi", "workers.sim", "workers.rl", "db",
                   "backend"},
    "workers/rewards": {"torch", "sqlalchemy", "fastapi", "db", "backend"},
    "workers/rl": {"sqlalchemy", "fastapi", "db", "backend", "workers.gp", "workers.human",
                   "workers.jobs", "workers.runner", "workers.cli"},
    "workers/pipeline": {"sqlalchemy", "fastapi", "db", "backend", "workers.jobs",
                         "workers.runner", "workers.cli"},
    # HTTP-free parts of backend/ (e.g. backend.studies) are shared code, routes are not
    # The study runs through the pipeline in-process or through the REST API, never the store
    "workers/reproduce": {"sqlalchemy", "fastapi", "db", "backend", "workers.jobs",
                          "workers.runner"},
    "workers/jobs": {"fastapi", "backend.app", "backend.routes", "workers.runner", "workers.cli",
                     "torch"},
    "workers/runner": {"fastapi", "backend", "workers.cli", "workers.rl", "workers.pipeline",
                       "torch"},
    "workers/cli": {"workers.jobs.train", "workers.jobs.evaluate", "workers.rl.train",
                    "workers.runner.execute", "sqlalchemy"},
    "db": {"torch", "fastapi", "workers.rl", "backend"},
    "backend": {"torch", "workers.rl"},
}  # fmt: skip


def imported_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def violates(name: str, banned: set[str]) -> bool:
    return any(name == b or name.startswith(b + ".") for b in banned)


@pytest.mark.parametrize("folder", sorted(FORBIDDEN))
def test_static_imports_follow_the_design(folder):
    files = sorted((ROOT / folder).rglob("*.py"))
    bad = [
        f"{f.relative_to(ROOT)} imports {name}"
        for f in files
        for name in sorted(imported_modules(f))
        if violates(name, FORBIDDEN[folder])
    ]
    assert not bad, "\n".join(bad)


def _modules(folder: str) -> list[str]:
    out = []
    for f in sorted((ROOT / folder).rglob("*.py")):
        rel = f.relative_to(ROOT).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        if "migrations" in parts or parts[-1] == "__main__":
            continue
        out.append(".".join(parts))
    return out


@pytest.mark.parametrize(
    "folder, banned",
    [("workers/sim", ["torch", "sqlalchemy", "fastapi", "sklearn"]),
     ("backend", ["torch"]), ("db", ["torch"]),
     ("workers/rl", ["sqlalchemy", "fastapi", "workers.gp", "workers.human", "workers.pipeline",
                     "workers.jobs", "workers.cli"]),
     ("workers/jobs", ["torch", "workers.sim", "workers.rl.train", "workers.pipeline.training"]),
     ("workers/runner", ["torch", "workers.rl", "workers.pipeline"]),
     ("workers/cli", ["torch", "sqlalchemy", "workers.sim", "workers.rl.train"])],
)  # fmt: skip
def test_runtime_imports_do_not_load_forbidden_packages(folder, banned):
    mods = _modules(folder)
    code = (
        "import importlib, sys\n"
        f"for m in {mods!r}: importlib.import_module(m)\n"
        f"loaded = [b for b in {banned!r} if b in sys.modules]\n"
        "print(','.join(loaded))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "", f"{folder} loads {out.stdout.strip()}"
