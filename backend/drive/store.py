"""Storing a person's finished rounds, and finding where a session left off.

A round is written in one transaction when it ends (`db.store.save_drive`), so a dropped
connection never leaves half a round behind and never loses a finished one.
"""

from __future__ import annotations

from sqlalchemy import select

from db.engine import Database
from db.models import Drive, Driver
from db.store import save_drive
from workers.human.drive import Drive as DriveRecord


class NameTaken(ValueError):
    """The participant name belongs to a driver that is not a person."""


def check_participant(db: Database, name: str) -> None:
    with db.read() as s:
        kind = s.scalar(select(Driver.kind).where(Driver.name == name))
    if kind is not None and kind != "person":
        raise NameTaken(f"{name!r} is a {kind} driver's name; choose another name")


def store_round(db: Database, record: DriveRecord) -> int:
    """Write one round; returns the drive's id."""
    with db.write() as s:
        return int(save_drive(s, record).id)


def next_round(db: Database, participant: str, session_key: str) -> int:
    """The first round of this session not yet completed (1 for a new session)."""
    with db.read() as s:
        rows = s.execute(
            select(Drive.round, Drive.meta)
            .join(Driver, Driver.id == Drive.driver_id)
            .where(Driver.name == participant, Drive.source == "person")
        ).all()
    done = [
        r.round
        for r in rows
        if (r.meta or {}).get("session") == session_key and (r.meta or {}).get("completed")
    ]
    return max(done, default=0) + 1


def person_names(db: Database) -> list[str]:
    with db.read() as s:
        return list(
            s.scalars(select(Driver.name).where(Driver.kind == "person").order_by(Driver.name))
        )
