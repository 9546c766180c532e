"""One progress bar per stage of a study; the CLI draws them with tqdm, tests pass `Silent`."""

from __future__ import annotations

from typing import Any, Protocol


class Bar(Protocol):
    def update(self, n: float = 1) -> Any: ...
    def set_postfix_str(self, s: str = "", refresh: bool = True) -> Any: ...
    def close(self) -> Any: ...


class StageBars(Protocol):
    def __call__(self, stage: str, total: float, unit: str) -> Bar: ...


class _NoBar:
    n: float = 0.0

    def update(self, n: float = 1) -> None:
        self.n += n

    def set_postfix_str(self, s: str = "", refresh: bool = True) -> None:
        pass

    def close(self) -> None:
        pass


def silent(stage: str, total: float, unit: str) -> Bar:
    return _NoBar()


def tqdm_bars(stage: str, total: float, unit: str) -> Bar:
    from tqdm import tqdm

    return tqdm(total=total, unit=unit, desc=f"{stage:<10}", smoothing=0.1, leave=True)
