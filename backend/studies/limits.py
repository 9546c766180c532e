"""Rate limits of the voting side: token buckets per voter and per address, in memory.

Per API process (a second process keeps its own buckets). Limits come from the environment
so that a deployment behind one NAT (a classroom) or the benchmark on loopback can raise the
per-address ones: `DRIVELAB_VOTE_PER_VOTER_PER_MIN`, `DRIVELAB_VOTE_PER_ADDRESS_PER_MIN`,
`DRIVELAB_VOTERS_PER_ADDRESS_PER_MIN` (0 turns one off).
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass, field

# A voter watches a 20 s clip per vote: 30 a minute is a generous ceiling for a person.
VOTES_PER_VOTER_PER_MIN = 30.0
# One address may be a whole room behind NAT.
VOTES_PER_ADDRESS_PER_MIN = 600.0
VOTERS_PER_ADDRESS_PER_MIN = 30.0
# A bucket holds this many seconds' worth of its rate (bursts), at least 5 tokens.
BURST_S = 20.0
MAX_KEYS = 100_000


def _env(name: str, default: float) -> float:
    raw = os.environ.get(name)
    return float(raw) if raw not in (None, "") else default


@dataclass
class Bucket:
    per_min: float
    tokens: float = 0.0
    stamp: float = 0.0

    @property
    def capacity(self) -> float:
        return max(5.0, self.per_min * BURST_S / 60.0)


@dataclass
class Limiter:
    """`allow(key)` takes one token of `key`'s bucket; False (and retry seconds) when empty."""

    per_min: float
    _buckets: dict[str, Bucket] = field(default_factory=dict)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def allow(self, key: str, now: float | None = None) -> tuple[bool, float]:
        if self.per_min <= 0:
            return True, 0.0
        now = time.monotonic() if now is None else now
        with self._lock:
            b = self._buckets.get(key)
            if b is None:
                if len(self._buckets) >= MAX_KEYS:
                    # Forget the stalest half rather than grow without bound.
                    keep = sorted(self._buckets.items(), key=lambda kv: kv[1].stamp)
                    self._buckets = dict(keep[len(keep) // 2 :])
                b = Bucket(self.per_min)
                b.tokens, b.stamp = b.capacity, now
                self._buckets[key] = b
            b.tokens = min(b.capacity, b.tokens + (now - b.stamp) * self.per_min / 60.0)
            b.stamp = now
            if b.tokens >= 1.0:
                b.tokens -= 1.0
                return True, 0.0
            return False, (1.0 - b.tokens) * 60.0 / self.per_min


@dataclass
class VoteLimits:
    votes_per_voter: Limiter
    votes_per_address: Limiter
    voters_per_address: Limiter

    @classmethod
    def from_env(cls) -> VoteLimits:
        return cls(
            Limiter(_env("DRIVELAB_VOTE_PER_VOTER_PER_MIN", VOTES_PER_VOTER_PER_MIN)),
            Limiter(_env("DRIVELAB_VOTE_PER_ADDRESS_PER_MIN", VOTES_PER_ADDRESS_PER_MIN)),
            Limiter(_env("DRIVELAB_VOTERS_PER_ADDRESS_PER_MIN", VOTERS_PER_ADDRESS_PER_MIN)),
        )
