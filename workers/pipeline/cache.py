"""Where the pipeline keeps what it builds once and reuses: `$DRIVELAB_HOME/cache/<name>/`.

The pipeline does not import the store (`db`), so it reads the same environment variable
and default as `db.engine.StoreSettings`; a test of both keeps them equal.
"""

from __future__ import annotations

import os
from pathlib import Path

DEFAULT_HOME = "~/.drivelab"  # db.engine.DEFAULT_HOME, the same folder


def cache_dir(name: str) -> Path:
    """`$DRIVELAB_HOME/cache/<name>` (not created)."""
    home = os.environ.get("DRIVELAB_HOME") or DEFAULT_HOME
    return Path(home).expanduser() / "cache" / name
