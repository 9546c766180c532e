"""The voter's hot path: a few small SQL statements per request and caches of what never
changes once a study is open (its items, its clips' bytes, a voter's id and order).

What may change is read fresh, or nearly: a study's status is cached for at most
STUDY_TTL_S (pausing takes effect within that), a voter's votes are always read from the
database (every API process sees every vote). The admin side and the tests use
`backend.studies.crud`, which states the same rules through the ORM.

On an SQLite file the reads go through `_Reads`: one read-only sqlite3 connection per
thread, no SQLAlchemy. A read through `engine.connect()` (pool checkout, BEGIN, execute,
rollback, return) cost 260 µs of CPU around a statement of a few µs, measured in-process;
on its own connection it is 10-30 µs, cheap enough for the event loop (README, "Turing
test", "Load"). Writes stay on SQLAlchemy's write engine (BEGIN IMMEDIATE).
"""

from __future__ import annotations

import contextlib
import hashlib
import hmac
import random
import secrets
import sqlite3
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

from sqlalchemy import text
from sqlalchemy.engine import make_url

from backend.exceptions import Conflict, Invalid, NotFound
from backend.studies.crud import HUMAN_TRUTHS, PAIR_ANSWERS, SINGLE_ANSWERS, token_hash
from db.engine import SQLITE_BUSY_TIMEOUT_S, SQLITE_PRAGMAS, Database, is_sqlite
from db.models import utcnow

STUDY_TTL_S = 1.0
MAX_CACHED = 20_000
# Clip bytes kept per API process: 1,280 clips of a real clip's 52 KB. A clip never changes
# once its study is built (a rebuild makes new public ids), so a kept one is never stale.
CLIP_CACHE_BYTES = 64 * 2**20
# The vote writer's connection is set up as db/engine.py sets up the engine's, but for the
# checkpoints: SQLite runs one inside the COMMIT that takes the log past 1,000 pages, and on
# this machine that took 15-27 ms (it syncs the log and the database) while the vote that
# triggered it, and every vote queued behind it on `write_lock`, waited. Here a thread of
# its own runs it after every CHECKPOINT_EVERY_COMMITS commits, outside the lock; a PASSIVE
# checkpoint blocks no reader and no writer.
WRITER_PRAGMAS = (*SQLITE_PRAGMAS, "PRAGMA wal_autocheckpoint=0")
# A vote adds 2-4 pages to the log: about SQLite's own 1,000-page default.
CHECKPOINT_EVERY_COMMITS = 300
# How SQLAlchemy's SQLite DateTime stores a naive datetime (and parses it back).
SQLITE_TIME = "%Y-%m-%d %H:%M:%S.%f"
# A write transaction's statement runner: SQL with `:name` parameters -> its first row.
_Tx = Callable[[str, dict[str, Any]], "tuple[Any, ...] | None"]


@dataclass(frozen=True)
class StudyRow:
    id: int
    slug: str
    mode: str
    status: str
    secret: str
    show_labels: bool
    intro: str
    consent: str
    clip_length_s: float
    human_truths: tuple[str, ...]


@dataclass(frozen=True)
class ItemRow:
    id: int
    public_id: str
    clips: tuple[str, ...]  # public ids of its clips, left to right
    truth: str
    human_side: str


class _LRU(OrderedDict[Any, Any]):
    def __init__(self, size: int) -> None:
        super().__init__()
        self.size = size
        self.lock = threading.Lock()

    def get_(self, key: Any) -> Any:
        with self.lock:
            value = self.get(key)
            if value is not None:
                self.move_to_end(key)
            return value

    def put(self, key: Any, value: Any) -> None:
        with self.lock:
            self[key] = value
            self.move_to_end(key)
            while len(self) > self.size:
                self.popitem(last=False)


class WriteBusy(Exception):
    """The write lock is taken and the caller asked not to wait: nothing was written."""


class _ClipCache:
    """(study id, clip public id) -> (payload, etag), least recently used first out, bounded
    by the bytes it holds. Which clips it holds depends on what voters asked for, never on a
    clip's truth: a hit is as fast for a human clip as for an agent one."""

    def __init__(self, max_bytes: int) -> None:
        self.max_bytes = max_bytes
        self.bytes = 0
        self._entries: OrderedDict[tuple[int, str], tuple[bytes, str]] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: tuple[int, str]) -> tuple[bytes, str] | None:
        with self._lock:
            hit = self._entries.get(key)
            if hit is not None:
                self._entries.move_to_end(key)
            return hit

    def put(self, key: tuple[int, str], value: tuple[bytes, str]) -> None:
        size = len(value[0])
        if size > self.max_bytes:
            return
        with self._lock:
            old = self._entries.pop(key, None)
            if old is not None:
                self.bytes -= len(old[0])
            self._entries[key] = value
            self.bytes += size
            while self.bytes > self.max_bytes:
                _, dropped = self._entries.popitem(last=False)
                self.bytes -= len(dropped[0])


class _Reads:
    """Small reads: on an SQLite file, one read-only sqlite3 connection per thread (each
    statement its own snapshot, so a vote committed by any process is seen by the next read);
    on any other store, SQLAlchemy's pool. The SQL is the same for both (`:name` parameters)."""

    def __init__(self, db: Database) -> None:
        self.engine = db.engine
        url = make_url(db.url)
        file = url.get_backend_name() == "sqlite" and url.database not in (None, "", ":memory:")
        self.path: str | None = str(url.database) if file else None
        self._local = threading.local()
        self._conns: list[sqlite3.Connection] = []
        self._conns_lock = threading.Lock()

    @property
    def local(self) -> bool:
        """Whether a read is a local file read (a few µs), not a network round trip."""
        return self.path is not None

    def all(self, sql: str, params: dict[str, Any]) -> list[tuple[Any, ...]]:
        if self.path is None:
            with self.engine.connect() as conn:
                return [tuple(r) for r in conn.execute(text(sql), params)]
        conn: sqlite3.Connection | None = getattr(self._local, "conn", None)
        if conn is None:
            # One per thread, used only by it; `close` (at shutdown) may close it from another.
            conn = sqlite3.connect(
                self.path,
                isolation_level=None,
                timeout=SQLITE_BUSY_TIMEOUT_S,
                check_same_thread=False,
            )
            conn.execute("PRAGMA query_only=ON")
            self._local.conn = conn
            with self._conns_lock:
                self._conns.append(conn)
        return conn.execute(sql, params).fetchall()

    def close(self) -> None:
        with self._conns_lock:
            conns, self._conns = self._conns, []
        for conn in conns:
            conn.close()
        self._local = threading.local()


class VoteStore:
    def __init__(self, db: Database) -> None:
        self.db = db
        self._reads = _Reads(db)
        self._studies = _LRU(1000)  # slug -> (StudyRow, fetched at)
        self._items = _LRU(1000)  # study id -> ({public id: ItemRow}, {item id: ItemRow})
        self._clips = _ClipCache(CLIP_CACHE_BYTES)
        self._write_conns: dict[bool, sqlite3.Connection] = {}  # wait -> connection
        self._commits = 0  # since the last checkpoint began (under write_lock)
        self._checkpointing = threading.Event()
        self._voters = _LRU(MAX_CACHED)  # (study id, token hash) -> (voter id)
        self._orders = _LRU(MAX_CACHED)  # voter id -> [item ids]
        # On SQLite, one writer per process at a time. SQLite has one write lock, and a
        # connection that finds it taken polls it, sleeping up to 100 ms between tries, so
        # with dozens of request threads contending, the lock sat free while its waiters
        # slept (measured in the README, "Turing test", "Load"). Queued on this lock, the
        # next thread goes the moment the last one committed; only the other API processes'
        # writers are left to poll. PostgreSQL locks rows, not the database: no queue there.
        self._lock = threading.Lock() if is_sqlite(db.engine) else None
        self.write_lock: contextlib.AbstractContextManager[Any] = (
            self._lock if self._lock is not None else contextlib.nullcontext()
        )

    def close(self) -> None:
        """Close this store's own SQLite connections (the app's shutdown, beside the
        database's `dispose`); a later call opens new ones."""
        with self.write_lock:
            conns, self._write_conns = list(self._write_conns.values()), {}
        for conn in conns:
            conn.close()
        self._reads.close()

    @property
    def reads_are_local(self) -> bool:
        """Whether every read of the voter's hot path is a local SQLite read, quick enough
        to run on the event loop rather than hop to a worker thread."""
        return self._reads.local

    def forget(self, slug: str) -> None:
        """Drop a study's cached row (its status changed)."""
        with self._studies.lock:
            self._studies.pop(slug, None)

    # -- reads -------------------------------------------------------------------------

    def _all(self, sql: str, params: dict[str, Any]) -> list[tuple[Any, ...]]:
        return self._reads.all(sql, params)

    def study(self, slug: str) -> StudyRow:
        hit = self._studies.get_(slug)
        now = time.monotonic()
        if hit is not None and now - hit[1] < STUDY_TTL_S:
            return hit[0]
        rows = self._all(
            "SELECT id, slug, mode, status, secret, show_labels, intro, consent, clip_length_s,"
            " config FROM studies WHERE slug = :slug",
            {"slug": slug},
        )
        if not rows or rows[0][3] == "draft":
            raise NotFound("study", repr(slug), ["path", "study"])
        sid, slug_, mode, status, secret, labels, intro, consent, length_s, raw = rows[0]
        config = raw if isinstance(raw, dict) else _json(raw)
        row = StudyRow(
            sid, slug_, mode, status, secret, bool(labels), intro, consent, float(length_s),
            tuple(config.get("human_truths") or ()),
        )  # fmt: skip
        self._studies.put(slug, (row, now))
        return row

    def items(self, study: StudyRow) -> dict[str, ItemRow]:
        return self._item_maps(study)[0]

    def _item_maps(self, study: StudyRow) -> tuple[dict[str, ItemRow], dict[int, ItemRow]]:
        cached = self._items.get_(study.id)
        if cached is not None:
            return cached  # type: ignore[no-any-return]
        rows = self._all(
            "SELECT i.id, i.public_id, i.truth, i.human_side, a.public_id AS a,"
            " b.public_id AS b FROM study_items i JOIN study_clips a ON a.id = i.clip_a_id"
            " LEFT JOIN study_clips b ON b.id = i.clip_b_id WHERE i.study_id = :sid",
            {"sid": study.id},
        )
        items = {
            public: ItemRow(item_id, public, (a,) if b is None else (a, b), truth, human_side)
            for item_id, public, truth, human_side, a, b in rows
        }
        maps = items, {i.id: i for i in items.values()}
        # Open studies never rebuild their clips, so their items are kept for good.
        self._items.put(study.id, maps)
        return maps

    def voter(self, study: StudyRow, token: str | None) -> int | None:
        if not token or len(token) > 64:
            return None
        key = (study.id, token_hash(token))
        hit = self._voters.get_(key)
        if hit is not None:
            return int(hit)
        rows = self._all(
            "SELECT id FROM study_voters WHERE token_hash = :h AND study_id = :sid",
            {"h": key[1], "sid": study.id},
        )
        if not rows:
            return None
        self._voters.put(key, rows[0][0])
        return int(rows[0][0])

    def order(self, study: StudyRow, voter_id: int) -> list[int]:
        """The voter's own random order, keyed by the study secret (stable across reloads)."""
        hit = self._orders.get_(voter_id)
        if hit is not None:
            return hit
        ids = sorted(i.id for i in self.items(study).values())
        seed = hmac.new(study.secret.encode(), f"order:{voter_id}".encode(), hashlib.sha256)
        random.Random(seed.digest()).shuffle(ids)
        self._orders.put(voter_id, ids)
        return ids

    def voted(self, voter_id: int) -> set[int]:
        rows = self._all("SELECT item_id FROM study_votes WHERE voter_id = :v", {"v": voter_id})
        return {r[0] for r in rows}

    def progress(self, study: StudyRow, voter_id: int | None) -> tuple[int, int]:
        total = len(self.items(study))
        if voter_id is None:
            return 0, total
        rows = self._all("SELECT count(*) FROM study_votes WHERE voter_id = :v", {"v": voter_id})
        return int(rows[0][0]), total

    def next_item(self, study: StudyRow, voter_id: int) -> dict[str, Any]:
        items, by_id = self._item_maps(study)
        done = self.voted(voter_id)
        answer: dict[str, Any] = {"done": len(done), "total": len(items), "item": None, "clips": []}
        for item_id in self.order(study, voter_id):
            if item_id not in done:
                it = by_id[item_id]
                answer["item"], answer["clips"] = it.public_id, list(it.clips)
                break
        return answer

    def clip(self, study: StudyRow, public_id: str) -> tuple[bytes, str]:
        """A clip's bytes and ETag, read once per process and then served from memory."""
        key = (study.id, public_id)
        hit = self._clips.get(key)
        if hit is not None:
            return hit
        rows = self._all(
            "SELECT payload, etag FROM study_clips WHERE public_id = :p AND study_id = :sid",
            {"p": public_id, "sid": study.id},
        )
        if not rows:
            raise NotFound("clip", repr(public_id), ["path", "clip"])
        found = bytes(rows[0][0]), str(rows[0][1])
        self._clips.put(key, found)
        return found

    # -- writes ------------------------------------------------------------------------

    @contextlib.contextmanager
    def _write(self, wait: bool = True) -> Iterator[_Tx]:
        """One write transaction (BEGIN IMMEDIATE on SQLite), committed when the block ends;
        yields `one(sql, params)`, which runs a statement and returns its first row.

        `wait=False` (an SQLite file only: the event loop's try) raises WriteBusy at once,
        before anything is written, where this process's lock or SQLite's is taken."""
        if wait:
            with self.write_lock, self._transaction(wait=True) as one:
                yield one
            return
        if self._lock is None or self._reads.path is None:
            raise WriteBusy()
        if not self._lock.acquire(blocking=False):
            raise WriteBusy()
        try:
            with self._transaction(wait=False) as one:
                yield one
        finally:
            self._lock.release()

    @contextlib.contextmanager
    def _transaction(self, wait: bool = True) -> Iterator[_Tx]:
        if self._reads.path is None:
            with self.db.write_engine.begin() as conn:
                yield lambda sql, params: _first(conn.execute(text(sql), params))
            return
        # SQLite: this process's write connections, used only under `write_lock`. Not
        # SQLAlchemy's: its pool checkout, BEGIN, statement and commit cost 0.4 ms of CPU
        # against 20 µs here (measured in-process). Their settings are the engine's
        # (db/engine.py); synchronous=NORMAL in WAL mode keeps a commit through a killed
        # process, so an acknowledged vote is in the database (tests/backend/test_vote_kill.py).
        conn = self._writer(wait)
        try:
            conn.execute("BEGIN IMMEDIATE")
        except sqlite3.OperationalError as exc:
            if not wait and exc.sqlite_errorcode & 0xFF == sqlite3.SQLITE_BUSY:
                raise WriteBusy() from exc
            raise
        try:
            yield lambda sql, params: conn.execute(sql, params).fetchone()
            conn.execute("COMMIT")
        except BaseException:
            if conn.in_transaction:
                conn.execute("ROLLBACK")
            raise
        self._commits += 1
        if self._commits >= CHECKPOINT_EVERY_COMMITS and not self._checkpointing.is_set():
            self._commits = 0
            self._checkpointing.set()
            threading.Thread(target=self._checkpoint, name="vote-checkpoint", daemon=True).start()

    def _checkpoint(self) -> None:
        """Copy the log into the database (PASSIVE: whatever no reader still needs)."""
        try:
            assert self._reads.path is not None
            conn = sqlite3.connect(
                self._reads.path, isolation_level=None, timeout=SQLITE_BUSY_TIMEOUT_S
            )
            try:
                conn.execute("PRAGMA wal_checkpoint(PASSIVE)").fetchone()
            finally:
                conn.close()
        except sqlite3.Error:
            pass  # the next one, or any other writer's automatic one, catches up
        finally:
            self._checkpointing.clear()

    def _writer(self, wait: bool) -> sqlite3.Connection:
        """The connection that waits for SQLite's lock (busy timeout 30 s, in a worker
        thread) or the one that does not (0 s, on the event loop)."""
        conn = self._write_conns.get(wait)
        if conn is None:
            assert self._reads.path is not None
            conn = sqlite3.connect(
                self._reads.path,
                isolation_level=None,
                check_same_thread=False,
                timeout=SQLITE_BUSY_TIMEOUT_S if wait else 0.0,
            )
            for pragma in WRITER_PRAGMAS:
                conn.execute(pragma)
            self._write_conns[wait] = conn
        return conn

    def _now(self) -> Any:
        """The time to store: SQLAlchemy's own text form on SQLite (what the ORM reads back),
        a datetime for SQLAlchemy elsewhere."""
        now = utcnow().replace(tzinfo=None)
        return now.strftime(SQLITE_TIME) if self._reads.path is not None else now

    def new_voter(self, study: StudyRow, address: str) -> tuple[int, str]:
        token = secrets.token_urlsafe(24)
        h = token_hash(token)
        addr = hmac.new(study.secret.encode(), address.encode(), hashlib.sha256).hexdigest()
        with self._write() as one:
            one(
                "INSERT INTO study_voters (study_id, token_hash, label, address_hash,"
                " created_at) VALUES (:sid, :h, :label, :addr, :t)",
                {"sid": study.id, "h": h, "label": secrets.token_hex(6), "addr": addr,
                 "t": self._now()},
            )  # fmt: skip
        return self.voter(study, token) or 0, token

    def vote(
        self,
        study: StudyRow,
        voter_id: int,
        item_public_id: str,
        answer: str,
        response_s: Any,
        wait: bool = True,
    ) -> dict[str, Any]:
        """Store one vote (a repeat is answered and counted once); committed before returning.

        `wait=False`: WriteBusy, with nothing written, where a write lock is taken."""
        if study.status != "open":
            raise Conflict(f"this study is {study.status}; votes are not taken now", [])
        item = self.items(study).get(item_public_id)
        if item is None:
            raise NotFound("clip", repr(item_public_id), ["body", "item"])
        allowed = SINGLE_ANSWERS if study.mode == "single" else PAIR_ANSWERS
        if answer not in allowed:
            raise Invalid(f"answer must be one of {', '.join(allowed)}", ["body", "answer"], answer)
        if study.mode == "single":
            correct = (answer == "person") == (item.truth in HUMAN_TRUTHS)
        else:
            correct = answer == item.human_side
        params = {"sid": study.id, "iid": item.id, "vid": voter_id, "a": answer, "c": correct,
                  "r": response_s, "t": self._now()}  # fmt: skip
        with self._write(wait) as one:
            # One statement on both stores: taken only while the study is open (whatever a
            # cache says), and a repeat hits the unique key and inserts nothing.
            stored = one(
                "INSERT INTO study_votes (study_id, item_id, voter_id, answer, correct,"
                " response_s, created_at) SELECT :sid, :iid, :vid, :a, :c, :r, :t"
                " WHERE EXISTS (SELECT 1 FROM studies WHERE id = :sid AND status = 'open')"
                " ON CONFLICT (voter_id, item_id) DO NOTHING RETURNING id",
                params,
            )
            if stored is None:
                row = one("SELECT status FROM studies WHERE id = :sid", {"sid": study.id})
                status = row[0] if row else None
                if status != "open":
                    self.forget(study.slug)
                    raise Conflict(f"this study is {status}; votes are not taken now", [])
        out: dict[str, Any] = {"item": item.public_id, "stored": stored is not None}
        if study.show_labels:
            first = self._all(
                "SELECT answer FROM study_votes WHERE voter_id = :v AND item_id = :i",
                {"v": voter_id, "i": item.id},
            )
            if study.mode == "single":
                out["truth"] = "person" if item.truth in HUMAN_TRUTHS else "computer"
                out["synthetic"] = item.truth == "synthetic"
            else:
                out["truth"] = item.human_side
            out["your_answer"] = first[0][0] if first else None
        out["done"], out["total"] = self.progress(study, voter_id)
        return out


def _first(result: Any) -> tuple[Any, ...] | None:
    row = result.first() if result.returns_rows else None
    return None if row is None else tuple(row)


def _json(raw: Any) -> dict[str, Any]:
    import json

    return json.loads(raw) if raw else {}
