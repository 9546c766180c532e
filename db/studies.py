"""Tables of the blind Turing test: studies, their clips and items, voters and votes.

A *clip* is one pre-built payload (the poses of one drive over one stretch, and the
stretch's geometry); an *item* is what a voter judges: one clip (single mode) or two clips
of the same stretch (pair mode). Voters only ever see the random public ids of both.
Migration: `db/migrations/versions/0006_studies.py`.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import (
    Boolean,
    Float,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    String,
    Text,
    UniqueConstraint,
)
from sqlalchemy.orm import Mapped, mapped_column

from db.models import Base, utcnow

STUDY_MODES = ("single", "pair")
STUDY_STATUSES = ("draft", "open", "paused", "closed")
# What built a clip: the kind of the human driver (person | synthetic) or an agent.
CLIP_TRUTHS = ("person", "synthetic", "agent")


class Study(Base):
    __tablename__ = "studies"

    id: Mapped[int] = mapped_column(primary_key=True)
    # The random id in the public link (/vote/<slug>): the row id would tell the count.
    slug: Mapped[str] = mapped_column(String(32), unique=True)
    name: Mapped[str] = mapped_column(String(128))
    mode: Mapped[str] = mapped_column(String(16))
    status: Mapped[str] = mapped_column(String(16), default="draft")
    # building | ready | failed: clips are built before a study may open.
    build_status: Mapped[str] = mapped_column(String(16), default="building")
    build_message: Mapped[str] = mapped_column(Text, default="")
    clip_length_s: Mapped[float] = mapped_column(Float)
    n_clips: Mapped[int] = mapped_column(Integer)
    intro: Mapped[str] = mapped_column(Text, default="")
    consent: Mapped[str] = mapped_column(Text, default="")
    show_labels: Mapped[bool] = mapped_column(Boolean, default=False)
    # The recipe: human drive ids, agent evaluation ids, stretches, the build seed.
    config: Mapped[dict[str, Any]] = mapped_column(default=dict)
    # Keys the per-voter order; never leaves the server.
    secret: Mapped[str] = mapped_column(String(64))
    open_when_built: Mapped[bool] = mapped_column(Boolean, default=False)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    opened_at: Mapped[datetime | None] = mapped_column()
    closed_at: Mapped[datetime | None] = mapped_column()


class StudyClip(Base):
    __tablename__ = "study_clips"

    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"), index=True)
    public_id: Mapped[str] = mapped_column(String(32), unique=True)
    truth: Mapped[str] = mapped_column(String(16))
    # The agent's label (its run and evaluation) or "" for a human clip.
    agent: Mapped[str] = mapped_column(String(128), default="")
    drive_id: Mapped[int | None] = mapped_column(ForeignKey("drives.id", ondelete="SET NULL"))
    stretch: Mapped[int] = mapped_column(Integer)
    payload: Mapped[bytes] = mapped_column(LargeBinary, deferred=True)
    etag: Mapped[str] = mapped_column(String(64))


class StudyItem(Base):
    __tablename__ = "study_items"

    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"), index=True)
    public_id: Mapped[str] = mapped_column(String(32), unique=True)
    clip_a_id: Mapped[int] = mapped_column(ForeignKey("study_clips.id", ondelete="CASCADE"))
    # Pair mode only: the second clip, shown on the right.
    clip_b_id: Mapped[int | None] = mapped_column(ForeignKey("study_clips.id", ondelete="CASCADE"))
    # Single: the clip's truth. Pair: the human clip's truth (person | synthetic).
    truth: Mapped[str] = mapped_column(String(16))
    # Pair mode: the side of the human clip (a | b); "" in single mode.
    human_side: Mapped[str] = mapped_column(String(1), default="")
    agent: Mapped[str] = mapped_column(String(128), default="")
    stretch: Mapped[int] = mapped_column(Integer)


class StudyVoter(Base):
    """An anonymous voter: the cookie holds a random id; only its SHA-256 is stored."""

    __tablename__ = "study_voters"

    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"), index=True)
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    # A short random label shown in the CSV export instead of anything linkable.
    label: Mapped[str] = mapped_column(String(16))
    # SHA-256 of the address with the study secret: counts per address, stores none.
    address_hash: Mapped[str] = mapped_column(String(64))
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class StudyVote(Base):
    __tablename__ = "study_votes"
    # One vote per voter per item: a repeat hits the constraint and is counted once.
    __table_args__ = (
        UniqueConstraint("voter_id", "item_id"),
        Index("ix_study_votes_study", "study_id", "id"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"))
    item_id: Mapped[int] = mapped_column(ForeignKey("study_items.id", ondelete="CASCADE"))
    voter_id: Mapped[int] = mapped_column(ForeignKey("study_voters.id", ondelete="CASCADE"))
    # Single: person | computer. Pair: a | b (the side picked as the person).
    answer: Mapped[str] = mapped_column(String(16))
    correct: Mapped[bool] = mapped_column(Boolean)
    # Seconds from the item being handed out to the vote (the voter's own pace).
    response_s: Mapped[float | None] = mapped_column(Float)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
