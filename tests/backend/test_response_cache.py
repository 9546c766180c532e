"""The response cache: one build per change, never an answer older than asked for."""

from __future__ import annotations

import asyncio

import pytest

from backend.response_cache import Body, VersionedCache, etag_matches


def test_concurrent_misses_build_once_and_a_newer_version_rebuilds() -> None:
    cache: VersionedCache[Body] = VersionedCache()
    calls: list[int | None] = []

    def builder(version: int):
        async def build(old: Body | None) -> Body:
            calls.append(None if old is None else old.version)
            await asyncio.sleep(0.01)  # the other requests arrive meanwhile
            return Body(version, f"v{version}".encode())

        return build

    async def main() -> None:
        bodies = await asyncio.gather(*(cache.get("k", 1, builder(1)) for _ in range(20)))
        assert {b.body for b in bodies} == {b"v1"} and calls == [None]
        assert (await cache.get("k", 1, builder(1))).body == b"v1" and calls == [None]
        # An older version asked for is served the newer entry; a newer one rebuilds,
        # handed the entry it replaces.
        assert (await cache.get("k", 0, builder(0))).body == b"v1"
        assert (await cache.get("k", 2, builder(2))).body == b"v2" and calls == [None, 1]
        # No counter: built every time, never stored.
        await cache.get("other", None, builder(3))
        await cache.get("other", None, builder(3))
        assert calls == [None, 1, None, None] and len(cache) == 1

    asyncio.run(main())
    assert cache.builds == 4


def test_a_failed_build_reaches_every_waiter_and_is_not_stored() -> None:
    cache: VersionedCache[Body] = VersionedCache()

    async def boom(_old: Body | None) -> Body:
        await asyncio.sleep(0.01)
        raise RuntimeError("database gone")

    async def ok(_old: Body | None) -> Body:
        return Body(1, b"fine")

    async def main() -> None:
        results = await asyncio.gather(
            *(cache.get("k", 1, boom) for _ in range(5)), return_exceptions=True
        )
        assert all(isinstance(r, RuntimeError) for r in results)
        assert len(cache) == 0
        assert (await cache.get("k", 1, ok)).body == b"fine"

    asyncio.run(main())


def test_a_cancelled_waiter_does_not_cancel_the_build_others_wait_for() -> None:
    cache: VersionedCache[Body] = VersionedCache()

    async def slow(_old: Body | None) -> Body:
        await asyncio.sleep(0.05)
        return Body(7, b"done")

    async def main() -> None:
        first = asyncio.ensure_future(cache.get("k", 7, slow))
        second = asyncio.ensure_future(cache.get("k", 7, slow))
        await asyncio.sleep(0.01)
        first.cancel()
        assert (await second).body == b"done"
        with pytest.raises(asyncio.CancelledError):
            await first
        assert cache.builds == 1 and len(cache) == 1

    asyncio.run(main())


def test_it_stays_within_its_bounds() -> None:
    cache: VersionedCache[Body] = VersionedCache(max_entries=3, max_bytes=4000)

    def build(n: int):
        async def b(_old: Body | None) -> Body:
            return Body(1, b"x" * n)

        return b

    async def main() -> None:
        for i in range(5):
            await cache.get(i, 1, build(10))
        assert len(cache) == 3
        await cache.get("big", 1, build(2000))  # over a quarter of the bytes: not kept
        assert len(cache) == 3 and "big" not in cache._items
        for i in range(3):
            await cache.get(("m", i), 1, build(900))
        assert cache._bytes <= 4000

    asyncio.run(main())


def test_etags_are_a_function_of_the_data_alone() -> None:
    # Two caches with one salt: two API processes serving one database.
    a, b = VersionedCache(salt=7), VersionedCache(salt=7)
    tag = a.etag("m", Body(3, b""), ("key", 1))
    assert tag is not None and tag.startswith('W/"m3-7-')
    assert tag == b.etag("m", Body(3, b""), ("key", 1))
    assert tag != a.etag("m", Body(4, b""), ("key", 1)) != a.etag("m", Body(3, b""), "other")
    assert tag != VersionedCache(salt=8).etag("m", Body(3, b""), ("key", 1))  # another database
    assert a.etag("m", Body(None, b""), "key") is None


def test_etag_is_the_same_in_another_interpreter() -> None:
    # `hash()` of a string differs between processes; the tag must not.
    import subprocess
    import sys

    code = (
        "from backend.response_cache import VersionedCache, Body;"
        "print(VersionedCache(salt=7).etag('r', Body(3, b''), ('runs', 'x', None)))"
    )
    tags = {
        subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=True
        ).stdout
        for _ in range(2)
    }
    assert len(tags) == 1


def test_if_none_match_takes_weak_tags_lists_and_star() -> None:
    tag = 'W/"r3-7-abc"'
    assert etag_matches(tag, tag)
    assert etag_matches('"r3-7-abc"', tag)  # weak comparison
    assert etag_matches('"x", W/"r3-7-abc" , "y"', tag)
    assert etag_matches("*", tag)
    assert not etag_matches('"r4-7-abc"', tag)
    assert not etag_matches(None, tag) and not etag_matches("", tag)
