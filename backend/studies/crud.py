"""Studies and their results without HTTP (the admin side); the voter's hot path, with the
same rules in a few plain SQL statements, is `backend/studies/voting.py`."""

from __future__ import annotations

import csv
import hashlib
import io
import secrets
from collections import defaultdict
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.exceptions import Conflict, NotFound
from backend.studies import stats
from db.models import utcnow
from db.studies import Study, StudyItem, StudyVote, StudyVoter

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
    marks = {round(i * (n - 1) / (CURVE_POINTS - 1)) for i in range(CURVE_POINTS)} if n else set()
    out: dict[str, list[float | int]] = {"n": [], "accuracy": [], "ci_low": [], "ci_high": []}
    running = 0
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


def iso(dt: datetime | None) -> str | None:
    return dt.isoformat() if dt else None
