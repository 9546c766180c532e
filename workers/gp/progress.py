"""The progress callback that long GP functions accept: (fraction 0..1, message)."""

from __future__ import annotations

from collections.abc import Callable

Progress = Callable[[float, str], None]


def scaled(progress: Progress | None, lo: float, hi: float, prefix: str = "") -> Progress | None:
    """A callback that maps a stage's own 0..1 onto [lo, hi] of the caller's progress."""
    if progress is None:
        return None

    def report(fraction: float, message: str) -> None:
        progress(lo + (hi - lo) * min(max(fraction, 0.0), 1.0), prefix + message)

    return report
