"""Accuracy against chance: Wilson interval, exact binomial test, d′ and the criterion.

Plain Python (no scipy in the API process); `tests/backend/test_studies_stats.py` checks
every function against scipy on known data.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from statistics import NormalDist

CHANCE = 0.5
# The paper's audience picked the human this often (one video, no interval): a reference line.
PAPER_ACCURACY = 0.40
CONFIDENCE = 0.95


def wilson_interval(correct: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion; (0, 1) when there is no data."""
    if n <= 0:
        return 0.0, 1.0
    z = NormalDist().inv_cdf(0.5 + confidence / 2)
    p = correct / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def binomial_p_value(correct: int, n: int) -> float:
    """Exact two-sided binomial test against 50 % (scipy's `binomtest(k, n).pvalue`).

    With p = 1/2 the distribution is symmetric, so the two-sided p is twice the smaller tail;
    integer arithmetic keeps it exact for any n a study reaches.
    """
    if n <= 0:
        return 1.0
    k = min(correct, n - correct)
    if 2 * k == n:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(k + 1))
    return min(1.0, 2 * tail / 2**n)


def d_prime(
    hits: int, n_signal: int, false_alarms: int, n_noise: int
) -> tuple[float | None, float | None]:
    """Sensitivity d′ = z(H) − z(F) and criterion c = −(z(H) + z(F)) / 2.

    The signal is a human clip and "yes" is the answer "Person". Rates use the log-linear
    correction (Hautus 1995: add 0.5 to each count, 1 to each total) so that a perfect or
    empty cell gives a finite value. None without clips of both kinds.
    """
    if n_signal <= 0 or n_noise <= 0:
        return None, None
    z = NormalDist().inv_cdf
    h = (hits + 0.5) / (n_signal + 1)
    f = (false_alarms + 0.5) / (n_noise + 1)
    return z(h) - z(f), -(z(h) + z(f)) / 2


@dataclass
class Summary:
    n: int
    correct: int
    accuracy: float | None
    ci_low: float
    ci_high: float
    p_value: float

    def to_dict(self) -> dict[str, float | int | None]:
        return asdict(self)


def summarise(correct: int, n: int) -> Summary:
    low, high = wilson_interval(correct, n)
    return Summary(
        n=n,
        correct=correct,
        accuracy=correct / n if n else None,
        ci_low=low,
        ci_high=high,
        p_value=binomial_p_value(correct, n),
    )
