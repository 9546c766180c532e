"""The voter's hot path: a few small SQL statements per request and caches of what never
changes once a study is open (its items, a voter's id and order).

What may change is read fresh, or nearly: a study's status is cached for at most
STUDY_TTL_S (pausing takes effect within that), a voter's votes are always read from the
database (every API process sees every vote). The admin side and the tests use
`backend.studies.crud`, which states the same rules through the ORM.
"""

from __future__ import annotations

import contextlib
import hashlib
import hmac
import random
import secrets
import threading
import time
from collections import OrderedDict
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from sqlalchemy import Connection, text

from backend.exceptions import Conflict, Invalid, NotFound
from backend.studies.crud import HUMAN_TRUTHS, PAIR_ANSWERS, SINGLE_ANSWERS, token_hash
from db.engine import Database, is_sqlite
from db.models import utcnow

STUDY_TTL_S = 1.0
MAX_CACHED = 20_000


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


class VoteStore:
    def __init__(self, db: Database) -> None:
        self.db = db
        self._studies = _LRU(1000)  # slug -> (StudyRow, fetched at)
        self._items = _LRU(1000)  # study id -> {public id: ItemRow}
        self._voters = _LRU(MAX_CACHED)  # (study id, token hash) -> (voter id)
        self._orders = _LRU(MAX_CACHED)  # voter id -> [item ids]
        # On SQLite, one writer per process at a time. SQLite has one write lock, and a
        # connection that finds it taken polls it, sleeping up to 100 ms between tries, so
        # with dozens of request threads contending, the lock sat free while its waiters
        # slept (measured in the README, "Turing test", "Load"). Queued on this lock, the
        # next thread goes the moment the last one committed; only the other API processes'
        # writers are left to poll. PostgreSQL locks rows, not the database: no queue there.
        self.write_lock: contextlib.AbstractContextManager[Any] = (
            threading.Lock() if is_sqlite(db.engine) else contextlib.nullcontext()
        )

    def forget(self, slug: str) -> None:
        """Drop a study's cached row (its status changed)."""
        with self._studies.lock:
            self._studies.pop(slug, None)

    # -- reads -------------------------------------------------------------------------

    def _all(self, sql: str, params: dict[str, Any]) -> list[Any]:
        with self.db.engine.connect() as conn:
            return list(conn.execute(text(sql), params).all())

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
        if not rows or rows[0].status == "draft":
            raise NotFound("study", repr(slug), ["path", "study"])
        r = rows[0]
        config = r.config if isinstance(r.config, dict) else _json(r.config)
        row = StudyRow(
            r.id, r.slug, r.mode, r.status, r.secret, bool(r.show_labels), r.intro, r.consent,
            float(r.clip_length_s), tuple(config.get("human_truths") or ()),
        )  # fmt: skip
        self._studies.put(slug, (row, now))
        return row

    def items(self, study: StudyRow) -> dict[str, ItemRow]:
        cached = self._items.get_(study.id)
        if cached is not None:
            return cached
        rows = self._all(
            "SELECT i.id, i.public_id, i.truth, i.human_side, a.public_id AS a,"
            " b.public_id AS b FROM study_items i JOIN study_clips a ON a.id = i.clip_a_id"
            " LEFT JOIN study_clips b ON b.id = i.clip_b_id WHERE i.study_id = :sid",
            {"sid": study.id},
        )
        items = {
            r.public_id: ItemRow(
                r.id, r.public_id, (r.a,) if r.b is None else (r.a, r.b), r.truth, r.human_side
            )
            for r in rows
        }
        # Open studies never rebuild their clips, so their items are kept for good.
        self._items.put(study.id, items)
        return items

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
        self._voters.put(key, rows[0].id)
        return int(rows[0].id)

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
        return {r.item_id for r in rows}

    def progress(self, study: StudyRow, voter_id: int | None) -> tuple[int, int]:
        total = len(self.items(study))
        return (len(self.voted(voter_id)) if voter_id is not None else 0), total

    def next_item(self, study: StudyRow, voter_id: int) -> dict[str, Any]:
        items = self.items(study)
        by_id = {i.id: i for i in items.values()}
        done = self.voted(voter_id)
        answer: dict[str, Any] = {"done": len(done), "total": len(items), "item": None, "clips": []}
        for item_id in self.order(study, voter_id):
            if item_id not in done:
                it = by_id[item_id]
                answer["item"], answer["clips"] = it.public_id, list(it.clips)
                break
        return answer

    def clip(self, study: StudyRow, public_id: str) -> tuple[bytes, str]:
        rows = self._all(
            "SELECT payload, etag FROM study_clips WHERE public_id = :p AND study_id = :sid",
            {"p": public_id, "sid": study.id},
        )
        if not rows:
            raise NotFound("clip", repr(public_id), ["path", "clip"])
        return bytes(rows[0].payload), rows[0].etag

    # -- writes ------------------------------------------------------------------------

    @contextlib.contextmanager
    def _write(self) -> Iterator[Connection]:
        """One write transaction (BEGIN IMMEDIATE on SQLite), committed when the block ends."""
        with self.write_lock, self.db.write_engine.begin() as conn:
            yield conn

    def new_voter(self, study: StudyRow, address: str) -> tuple[int, str]:
        token = secrets.token_urlsafe(24)
        h = token_hash(token)
        addr = hmac.new(study.secret.encode(), address.encode(), hashlib.sha256).hexdigest()
        with self._write() as conn:
            conn.execute(
                text(
                    "INSERT INTO study_voters (study_id, token_hash, label, address_hash,"
                    " created_at) VALUES (:sid, :h, :label, :addr, :t)"
                ),
                {"sid": study.id, "h": h, "label": secrets.token_hex(6), "addr": addr,
                 "t": utcnow().replace(tzinfo=None)},
            )  # fmt: skip
        return self.voter(study, token) or 0, token

    def vote(
        self, study: StudyRow, voter_id: int, item_public_id: str, answer: str, response_s: Any
    ) -> dict[str, Any]:
        """Store one vote (a repeat is answered and counted once); committed before returning."""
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
                  "r": response_s, "t": utcnow().replace(tzinfo=None)}  # fmt: skip
        with self._write() as conn:
            # One statement on both stores: taken only while the study is open (whatever a
            # cache says), and a repeat hits the unique key and inserts nothing.
            stored = conn.execute(
                text(
                    "INSERT INTO study_votes (study_id, item_id, voter_id, answer, correct,"
                    " response_s, created_at) SELECT :sid, :iid, :vid, :a, :c, :r, :t"
                    " WHERE EXISTS (SELECT 1 FROM studies WHERE id = :sid AND status = 'open')"
                    " ON CONFLICT (voter_id, item_id) DO NOTHING RETURNING id"
                ),
                params,
            ).first()
            if stored is None:
                status = conn.execute(
                    text("SELECT status FROM studies WHERE id = :sid"), {"sid": study.id}
                ).scalar()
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
            out["your_answer"] = first[0].answer if first else None
        out["done"], out["total"] = self.progress(study, voter_id)
        return out


def _json(raw: Any) -> dict[str, Any]:
    import json

    return json.loads(raw) if raw else {}
