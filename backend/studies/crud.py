"""Studies, voters and votes without HTTP: the admin and the voting routes both call this.

The voter side reads only public ids; the truth of a clip never leaves this module on that
side except as the optional label after a vote (a study setting).
"""

from __future__ import annotations

import csv
import hashlib
import hmac
import io
import secrets
from collections import defaultdict
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.orm import Session

from backend.exceptions import Conflict, Invalid, NotFound
from backend.studies import stats
from db.models import utcnow
from db.studies import Study, StudyClip, StudyItem, StudyVote, StudyVoter

# Allowed status changes: (from, action) -> to.
TRANSITIONS = {
    ("draft", "open"): "open",
    ("paused", "open"): "open",
    ("open", "pause"): "paused",
    ("draft", "close"): "closed",
    ("open", "close"): "closed",
    ("paused", "close"): "closed",
}
SINGLE_ANSWERS = ("person", "computer")
PAIR_ANSWERS = ("a", "b")
HUMAN_TRUTHS = ("person", "synthetic")


def vote_path(study: Study) -> str:
    return f"/vote/{study.slug}"


def create_study(session: Session, fields: dict[str, Any]) -> Study:
    """A draft study; its clips are built by `backend.studies.clips.build_clips`."""
    study = Study(
        slug=secrets.token_urlsafe(9),
        name=fields["name"],
        mode=fields["mode"],
        status="draft",
        build_status="building",
        build_message="",
        clip_length_s=float(fields.get("clip_length_s", 20.0)),
        n_clips=int(fields.get("n_clips", 20)),
        intro=fields.get("intro", ""),
        consent=fields.get("consent", ""),
        show_labels=bool(fields.get("show_labels", False)),
        config={
            k: fields[k]
            for k in (
                "human_drive_ids",
                "evaluation_ids",
                "stretches_m",
                "human_job_id",
                "evaluation_job_ids",
            )
            if fields.get(k) is not None
        },
        secret=secrets.token_hex(32),
        open_when_built=bool(fields.get("open_when_built", False)),
    )
    session.add(study)
    session.flush()
    return study


def get_study(session: Session, study_id: int) -> Study:
    study = session.get(Study, study_id) if 1 <= study_id <= 2**62 else None
    if study is None:
        raise NotFound("study", study_id, ["path", "study_id"])
    return study


def change_status(session: Session, study: Study, action: str) -> Study:
    new = TRANSITIONS.get((study.status, action))
    if new is None:
        raise Conflict(f"a {study.status} study cannot {action}", ["path", "action"])
    if new == "open":
        if study.build_status != "ready":
            raise Conflict(
                f"the clips are not built yet ({study.build_status}"
                + (f": {study.build_message}" if study.build_message else "")
                + ")",
                ["path", "action"],
            )
        study.opened_at = study.opened_at or utcnow()
    if new == "closed":
        study.closed_at = utcnow()
    study.status = new
    return study


def counts(session: Session, study_ids: list[int]) -> dict[int, dict[str, int]]:
    out: dict[int, dict[str, int]] = {i: {"items": 0, "votes": 0, "voters": 0} for i in study_ids}
    if not study_ids:
        return out
    for table, key in ((StudyItem, "items"), (StudyVote, "votes"), (StudyVoter, "voters")):
        rows = session.execute(
            select(table.study_id, func.count())
            .where(table.study_id.in_(study_ids))
            .group_by(table.study_id)
        )
        for sid, n in rows:
            out[sid][key] = int(n)
    return out


# -- results ---------------------------------------------------------------------------


@dataclass
class _Tally:
    n: int = 0
    correct: int = 0

    def add(self, ok: bool) -> None:
        self.n += 1
        self.correct += int(ok)


def _summary(t: _Tally) -> dict[str, Any]:
    return stats.summarise(t.correct, t.n).to_dict()


def results(session: Session, study: Study) -> dict[str, Any]:
    """Accuracy against chance overall, per clip, per agent and per stretch; d′ in single mode."""
    rows = session.execute(
        select(StudyVote.answer, StudyVote.correct, StudyItem)
        .join(StudyItem, StudyItem.id == StudyVote.item_id)
        .where(StudyVote.study_id == study.id)
        .order_by(StudyVote.id)
    ).all()
    items = session.scalars(select(StudyItem).where(StudyItem.study_id == study.id)).all()
    total = _Tally()
    by_item: dict[int, _Tally] = defaultdict(_Tally)
    by_agent: dict[str, _Tally] = defaultdict(_Tally)
    by_stretch: dict[int, _Tally] = defaultdict(_Tally)
    hits = signal = false_alarms = noise = 0
    for answer, correct, item in rows:
        total.add(correct)
        by_item[item.id].add(correct)
        by_agent[item.agent].add(correct)
        by_stretch[item.stretch].add(correct)
        if study.mode == "single":
            if item.truth in HUMAN_TRUTHS:
                signal += 1
                hits += answer == "person"
            else:
                noise += 1
                false_alarms += answer == "person"
    out: dict[str, Any] = {
        "study_id": study.id,
        "mode": study.mode,
        "status": study.status,
        **_summary(total),
        "chance": stats.CHANCE,
        "paper_accuracy": stats.PAPER_ACCURACY,
        "confidence": stats.CONFIDENCE,
        "voters": session.scalar(
            select(func.count()).select_from(StudyVoter).where(StudyVoter.study_id == study.id)
        )
        or 0,
        "human_truths": sorted({i.truth for i in items if i.truth in HUMAN_TRUTHS}),
    }
    if study.mode == "single":
        d, c = stats.d_prime(hits, signal, false_alarms, noise)
        out |= {
            "d_prime": d,
            "criterion": c,
            "hit_rate": hits / signal if signal else None,
            "false_alarm_rate": false_alarms / noise if noise else None,
        }
    out["curve"] = _curve([bool(r[1]) for r in rows])
    out["by_clip"] = [
        {
            "clip": i.public_id,
            "truth": i.truth,
            "human_side": i.human_side or None,
            "agent": i.agent,
            "stretch": i.stretch,
            **_summary(by_item[i.id]),
        }
        for i in sorted(items, key=lambda i: (i.stretch, i.truth, i.public_id))
    ]
    out["by_agent"] = [{"agent": a, **_summary(t)} for a, t in sorted(by_agent.items())]
    stretches = study.config.get("stretches_m") or []
    out["by_stretch"] = [
        {
            "stretch": k,
            "start_m": stretches[k] if k < len(stretches) else None,
            **_summary(t),
        }
        for k, t in sorted(by_stretch.items())
    ]
    return out


CURVE_POINTS = 200


def _curve(correct: list[bool]) -> dict[str, list[float | int]]:
    """Accuracy and its Wilson interval after each vote, at most CURVE_POINTS of them."""
    n = len(correct)
    idx = sorted({round(i * (n - 1) / (CURVE_POINTS - 1)) for i in range(CURVE_POINTS)}) if n else []
    out: dict[str, list[float | int]] = {"n": [], "accuracy": [], "ci_low": [], "ci_high": []}
    running = 0
    marks = set(idx)
    for i, ok in enumerate(correct):
        running += ok
        if i in marks:
            low, high = stats.wilson_interval(running, i + 1)
            out["n"].append(i + 1)
            out["accuracy"].append(running / (i + 1))
            out["ci_low"].append(low)
            out["ci_high"].append(high)
    return out


CSV_COLUMNS = (
    "voter",
    "clip",
    "truth",
    "answer",
    "correct",
    "human_side",
    "agent",
    "stretch",
    "response_s",
    "time",
)


def votes_csv(session: Session, study: Study) -> str:
    rows = session.execute(
        select(StudyVote, StudyItem, StudyVoter.label)
        .join(StudyItem, StudyItem.id == StudyVote.item_id)
        .join(StudyVoter, StudyVoter.id == StudyVote.voter_id)
        .where(StudyVote.study_id == study.id)
        .order_by(StudyVote.id)
    ).all()
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for vote, item, label in rows:
        w.writerow(
            [
                label,
                item.public_id,
                item.truth,
                vote.answer,
                int(vote.correct),
                item.human_side,
                item.agent,
                item.stretch,
                "" if vote.response_s is None else f"{vote.response_s:.2f}",
                vote.created_at.isoformat(),
            ]
        )
    return buf.getvalue()


# -- the voter side --------------------------------------------------------------------


def token_hash(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


def address_hash(study: Study, address: str) -> str:
    return hmac.new(study.secret.encode(), address.encode(), hashlib.sha256).hexdigest()


def study_by_slug(session: Session, slug: str) -> Study:
    study = session.scalar(select(Study).where(Study.slug == slug)) if len(slug) <= 32 else None
    if study is None or study.status == "draft":
        raise NotFound("study", repr(slug), ["path", "study"])
    return study


def new_voter(session: Session, study: Study, address: str) -> tuple[StudyVoter, str]:
    token = secrets.token_urlsafe(24)
    voter = StudyVoter(
        study_id=study.id,
        token_hash=token_hash(token),
        label=secrets.token_hex(6),
        address_hash=address_hash(study, address),
    )
    session.add(voter)
    session.flush()
    return voter, token


def voter_of(session: Session, study: Study, token: str | None) -> StudyVoter | None:
    if not token or len(token) > 64:
        return None
    voter = session.scalar(select(StudyVoter).where(StudyVoter.token_hash == token_hash(token)))
    if voter is None or voter.study_id != study.id:
        return None
    return voter


def voter_order(study: Study, voter: StudyVoter, item_ids: list[int]) -> list[int]:
    """The voter's own random order: keyed by the study secret, stable across reloads."""
    key = study.secret.encode()

    def rank(item_id: int) -> bytes:
        return hmac.new(key, f"{voter.id}:{item_id}".encode(), hashlib.sha256).digest()

    return sorted(item_ids, key=rank)


def next_item(session: Session, study: Study, voter: StudyVoter) -> dict[str, Any]:
    items = session.execute(
        select(StudyItem.id, StudyItem.public_id, StudyItem.clip_a_id, StudyItem.clip_b_id).where(
            StudyItem.study_id == study.id
        )
    ).all()
    done = set(session.scalars(select(StudyVote.item_id).where(StudyVote.voter_id == voter.id)))
    by_id = {r.id: r for r in items}
    remaining = [i for i in voter_order(study, voter, list(by_id)) if i not in done]
    answer: dict[str, Any] = {"done": len(done), "total": len(items), "item": None, "clips": []}
    if remaining:
        r = by_id[remaining[0]]
        clip_ids = [r.clip_a_id] + ([r.clip_b_id] if r.clip_b_id is not None else [])
        pub = dict(
            session.execute(
                select(StudyClip.id, StudyClip.public_id).where(StudyClip.id.in_(clip_ids))
            ).all()
        )
        answer["item"] = r.public_id
        answer["clips"] = [pub[c] for c in clip_ids]
    return answer


def clip_payload(session: Session, study: Study, clip_public_id: str) -> tuple[bytes, str]:
    row = session.execute(
        select(StudyClip.payload, StudyClip.etag).where(
            StudyClip.public_id == clip_public_id, StudyClip.study_id == study.id
        )
    ).first()
    if row is None:
        raise NotFound("clip", repr(clip_public_id), ["path", "clip"])
    return bytes(row.payload), row.etag


def insert_vote(session: Session, values: dict[str, Any]) -> bool:
    """Insert a vote; a second one of the same voter and item does nothing. True if new."""
    dialect = session.get_bind().dialect.name
    insert = postgresql.insert if dialect == "postgresql" else sqlite.insert
    stmt = insert(StudyVote).values(**values).on_conflict_do_nothing().returning(StudyVote.id)
    # RETURNING, not rowcount: psycopg reports -1 for some statements.
    return session.execute(stmt).first() is not None


def prepare_vote(
    session: Session,
    study: Study,
    voter: StudyVoter,
    item_public_id: str,
    answer: str,
    response_s: float | None,
) -> tuple[StudyItem, dict[str, Any]]:
    """Check a vote (read only) and return its item and the row to insert."""
    if study.status != "open":
        raise Conflict(f"this study is {study.status}; votes are not taken now", [])
    item = session.scalar(
        select(StudyItem).where(
            StudyItem.public_id == item_public_id, StudyItem.study_id == study.id
        )
    )
    if item is None:
        raise NotFound("clip", repr(item_public_id), ["body", "item"])
    allowed = SINGLE_ANSWERS if study.mode == "single" else PAIR_ANSWERS
    if answer not in allowed:
        raise Invalid(f"answer must be one of {', '.join(allowed)}", ["body", "answer"], answer)
    if study.mode == "single":
        correct = (answer == "person") == (item.truth in HUMAN_TRUTHS)
    else:
        correct = answer == item.human_side
    return item, {
        "study_id": study.id,
        "item_id": item.id,
        "voter_id": voter.id,
        "answer": answer,
        "correct": correct,
        "response_s": response_s,
        "created_at": utcnow(),
    }


def vote_answer(
    session: Session, study: Study, voter: StudyVoter, item: StudyItem, stored: bool
) -> dict[str, Any]:
    out: dict[str, Any] = {"item": item.public_id, "stored": stored}
    if study.show_labels:
        # The vote that counts is the first one, never a later repeat.
        first = session.scalar(
            select(StudyVote.answer).where(
                StudyVote.voter_id == voter.id, StudyVote.item_id == item.id
            )
        )
        if study.mode == "single":
            out["truth"] = "person" if item.truth in HUMAN_TRUTHS else "computer"
            out["synthetic"] = item.truth == "synthetic"
        else:
            out["truth"] = item.human_side
        out["your_answer"] = first
    out["done"], out["total"] = progress(session, study, voter)
    return out


def progress(session: Session, study: Study, voter: StudyVoter | None) -> tuple[int, int]:
    total = (
        session.scalar(
            select(func.count()).select_from(StudyItem).where(StudyItem.study_id == study.id)
        )
        or 0
    )
    done = 0
    if voter is not None:
        done = (
            session.scalar(
                select(func.count()).select_from(StudyVote).where(StudyVote.voter_id == voter.id)
            )
            or 0
        )
    return int(done), int(total)


def iso(dt: datetime | None) -> str | None:
    return dt.isoformat() if dt else None
