"""Encoded answers of hot reads, kept while the data they came from is unchanged.

An entry holds a body and the version it was built at: a change counter of the data it came
from (`db.revisions`), read in the same snapshot as the data. A request reads the current
version first and is served an entry only if it is at least that new, so a cached answer is
never older than the database the request saw. When many requests miss at once (a write
has just changed the data, and every dashboard polls), one builds the entry and the others
wait for it: one encoding per change, not one per client. A build is handed the entry it
replaces, so an append-only series can extend the old body instead of encoding it anew.

Used from the event loop only (the async routes), which is why it needs no lock.
"""

from __future__ import annotations

import asyncio
import hashlib
from collections import OrderedDict
from collections.abc import Awaitable, Callable, Hashable
from dataclasses import dataclass
from typing import Generic, Protocol, TypeVar


class Entry(Protocol):
    @property
    def version(self) -> int | None: ...
    @property
    def body(self) -> bytes: ...
    @property
    def nbytes(self) -> int: ...  # memory it holds, body included


E = TypeVar("E", bound=Entry)


@dataclass(frozen=True)
class Body:
    """An entry that is just its body."""

    version: int | None
    body: bytes

    @property
    def nbytes(self) -> int:
        return len(self.body)


def etag_matches(if_none_match: str | None, etag: str) -> bool:
    """Whether an `If-None-Match` header names `etag`: a list, weak tags (`W/"..."`, the
    weak comparison of RFC 9110 that GET uses) and `*` included."""
    if not if_none_match:
        return False
    if if_none_match.strip() == "*":
        return True
    mine = etag.removeprefix("W/")
    return any(t.strip().removeprefix("W/") == mine for t in if_none_match.split(","))


class VersionedCache(Generic[E]):
    def __init__(
        self, max_entries: int = 256, max_bytes: int = 64 * 1024 * 1024, salt: int | str = 0
    ) -> None:
        self.max_entries = max_entries
        self.max_bytes = max_bytes
        # ETags carry it with the data's revision, and nothing of the process: every API
        # process serving one database tags an unchanged answer alike (`db.revisions.
        # database_id`), and a tag from another database never matches.
        self.salt = str(salt)
        self.builds = 0  # entries built (the tests count them)
        self._items: OrderedDict[Hashable, E] = OrderedDict()
        self._bytes = 0
        self._building: dict[tuple[Hashable, int], asyncio.Future[E]] = {}

    def __len__(self) -> int:
        return len(self._items)

    def etag(self, prefix: str, entry: Entry, key: Hashable) -> str | None:
        """A weak tag of the answer to `key` at the entry's revision: a function of the data
        only. (`hash()` is salted per process; the key's repr is not.)"""
        if entry.version is None:
            return None
        digest = hashlib.blake2b(repr(key).encode(), digest_size=6).hexdigest()
        return f'W/"{prefix}{entry.version}-{self.salt}-{digest}"'

    async def get(
        self, key: Hashable, version: int | None, build: Callable[[E | None], Awaitable[E]]
    ) -> E:
        """The entry of `key` at `version` or newer; `build(old entry or None)` makes it.

        `version` None means the data keeps no change counter: build every time. So does
        a cache of `max_entries=0`, which shares nothing (the benchmark's baseline).
        """
        if version is None or self.max_entries == 0:
            self.builds += 1
            return await build(None)
        held = self._items.get(key)
        if held is not None and held.version is not None and held.version >= version:
            self._items.move_to_end(key)
            return held
        flight = (key, version)
        fut = self._building.get(flight)
        if fut is None:
            # A task of its own: a waiting request that is cancelled (its client went away)
            # does not cancel the build that other requests wait for.
            fut = asyncio.ensure_future(build(held))
            self.builds += 1
            self._building[flight] = fut
            fut.add_done_callback(lambda f: self._done(key, flight, f))
        return await asyncio.shield(fut)

    def _done(self, key: Hashable, flight: tuple[Hashable, int], fut: asyncio.Future[E]) -> None:
        self._building.pop(flight, None)
        if fut.cancelled() or fut.exception() is not None:
            return  # every waiter sees the error; nothing is stored
        entry = fut.result()
        held = self._items.get(key)
        if entry.version is None or (held is not None and (held.version or 0) > entry.version):
            return  # nothing to compare it by, or a newer entry got here first
        self._put(key, entry)

    def _put(self, key: Hashable, entry: E) -> None:
        if entry.nbytes > self.max_bytes // 4:
            return
        old = self._items.pop(key, None)
        if old is not None:
            self._bytes -= old.nbytes
        self._items[key] = entry
        self._bytes += entry.nbytes
        while len(self._items) > self.max_entries or self._bytes > self.max_bytes:
            _, dropped = self._items.popitem(last=False)
            self._bytes -= dropped.nbytes
