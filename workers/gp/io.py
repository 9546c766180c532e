"""Compact storage of fitted GPs: one compressed npz (arrays + a JSON header), no pickle.

The same bytes go to a file or into a database blob. Arrays are stored at full float64
precision, so a reloaded fit predicts bit-identically.
"""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Any

import numpy as np

from workers.errors import UserError

FORMAT = "drivelab.gp"
FORMAT_VERSION = 1
_META_KEY = "__meta__"


def pack(arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> bytes:
    """Arrays plus a JSON-able header → npz bytes."""
    header = {"format": FORMAT, "version": FORMAT_VERSION, **meta}
    payload = dict(arrays)
    payload[_META_KEY] = np.frombuffer(json.dumps(header).encode("utf-8"), dtype=np.uint8)
    buf = io.BytesIO()
    np.savez_compressed(buf, **payload)
    return buf.getvalue()


def unpack(data: bytes) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """npz bytes → (arrays, header); refuses anything that is not a drivelab GP file."""
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except (OSError, ValueError) as exc:
        raise UserError(f"not a drivelab GP file ({exc}); fit one with `drivelab gp fit`") from exc
    raw = arrays.pop(_META_KEY, None)
    if raw is None:
        raise UserError("not a drivelab GP file (no header); fit one with `drivelab gp fit`")
    meta = json.loads(raw.tobytes().decode("utf-8"))
    if meta.get("format") != FORMAT:
        raise UserError(f"not a drivelab GP file (format {meta.get('format')!r})")
    if int(meta.get("version", 0)) > FORMAT_VERSION:
        raise UserError(
            f"GP file version {meta['version']} is newer than this drivelab "
            f"({FORMAT_VERSION}); upgrade drivelab"
        )
    return arrays, meta


def write_bytes(path: str | Path, data: bytes) -> None:
    Path(path).write_bytes(data)


def read_bytes(path: str | Path) -> bytes:
    p = Path(path)
    if not p.is_file():
        raise UserError(f"GP file {p} does not exist; fit one with `drivelab gp fit`")
    return p.read_bytes()
