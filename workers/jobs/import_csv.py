"""Job kind `import`: drives from a CSV file (the format of `workers.human.csvio`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from workers.jobs.params import ImportParams

KIND = "import"
Params = ImportParams


def resolve(path: str, data_dir: Path) -> Path:
    """`path` inside `data_dir/imports`; ValueError for anything that leads out of it (an
    absolute path, `..`, a link to elsewhere)."""
    folder = (data_dir / "imports").resolve()
    target = (folder / path).resolve()
    if folder not in target.parents:
        raise ValueError(f"{path!r} is not inside the imports folder {folder}")
    return target


def run(params: ImportParams, ctx: Any) -> dict[str, Any]:
    from db.store import save_drive
    from workers.human.csvio import read_drives

    path = resolve(params.path, ctx.db.data_dir)
    if not path.is_file():
        raise ValueError(f"{path} does not exist; put the CSV in {ctx.db.data_dir / 'imports'}")
    ctx.progress(0.1, f"reading {path.name}")
    drives = read_drives(path)
    if not drives:
        raise ValueError(f"{path} holds no drive")
    with ctx.transaction() as s:
        ids = [save_drive(s, d).id for d in drives]
        result = {"drives": len(ids), "drive_ids": ids}
        ctx.succeed_in(s, result)
    return result
