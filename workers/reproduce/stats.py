"""Intervals over seeds: the mean and Student's t 95 % interval of per-seed values."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

CONFIDENCE = 0.95


def finite(values: Sequence[Any]) -> list[float]:
    out = []
    for v in values:
        if v is None:
            continue
        f = float(v)
        if math.isfinite(f):
            out.append(f)
    return out


def seed_interval(values: Sequence[Any]) -> dict[str, Any] | None:
    """{mean, low, high, n, method} over the finite values; with one value the interval is
    that value (n = 1 says there is no spread to report); None without any."""
    xs = finite(values)
    if not xs:
        return None
    n = len(xs)
    mean = sum(xs) / n
    if n == 1:
        return {"mean": mean, "low": None, "high": None, "n": 1, "method": "one seed: no interval"}
    from scipy import stats

    sd = math.sqrt(sum((x - mean) ** 2 for x in xs) / (n - 1))
    half = float(stats.t.ppf(0.5 + CONFIDENCE / 2, n - 1)) * sd / math.sqrt(n)
    return {
        "mean": mean,
        "low": mean - half,
        "high": mean + half,
        "n": n,
        "method": f"t {CONFIDENCE:.0%} over {n} seeds",
    }


def fmt(value: Any, unit: str = "", digits: int = 2) -> str:
    if value is None:
        return "—"
    if unit == "%":
        return f"{100 * float(value):.1f} %"
    text = f"{float(value):+.{digits}f}" if unit == "km/h" else f"{float(value):.{digits}f}"
    return f"{text} {unit}".strip()


def fmt_interval(iv: dict[str, Any] | None, unit: str = "", digits: int = 2) -> str:
    if iv is None:
        return "not measured"
    if iv["low"] is None:
        return f"{fmt(iv['mean'], unit, digits)} (1 seed)"
    lo, hi = fmt(iv["low"], unit, digits), fmt(iv["high"], unit, digits)
    return f"{fmt(iv['mean'], unit, digits)} [{lo}, {hi}] (n = {iv['n']})"
