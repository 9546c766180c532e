"""One person's driving session on the real simulator, without any network or database.

The session is the paper's protocol: practice rounds, then recorded rounds, numbered from 1
in driving order (the first `practice_rounds` carry the practice flag, as synthetic
sessions do). Every round starts at the start line in the right lane. A crash, leaving the
road, turning round or stopping ends the round as the environment ends an episode: the
attempt becomes a practice drive (meta `attempt_of` = the round it tried) and the same
round starts again. A round is complete after one lap, or after `round_length_m` when
whoever set up the session asked for shorter rounds.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from workers.human.drive import COLUMNS, SAMPLE_RATE_HZ, Drive, sample_row

MAX_ROUNDS = 20
MIN_ROUND_LENGTH_M = 30.0
NEAR_AHEAD_M = 300.0  # barricades reported to the page this far ahead (the sensor's range)
NEAR_BEHIND_M = 30.0


@dataclass(frozen=True)
class SessionPlan:
    track: str = "paper"
    layout: str = "paper17"
    layout_seed: int | None = None
    practice_rounds: int = 2
    rounds: int = 8  # recorded rounds
    round_length_m: float | None = None  # None: one lap

    @property
    def total_rounds(self) -> int:
        return self.practice_rounds + self.rounds

    def is_practice(self, round_number: int) -> bool:
        return round_number <= self.practice_rounds


@dataclass
class RoundEnd:
    """A round that ended: `drive` is ready to store; `completed` is False for an attempt
    that crashed or left the road (stored as practice, the round starts again)."""

    round: int
    practice: bool
    completed: bool
    reason: str
    drive: Drive
    next_round: int | None  # None: the session is over


@dataclass
class DriveSession:
    participant: str
    plan: SessionPlan
    session_key: str
    next_round: int = 1  # the round the next start drives (after a reconnect: the next unfinished)
    attempts: dict[int, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        from workers.sim import DrivingEnv

        self.env = DrivingEnv(
            self.plan.track, self.plan.layout, self.plan.layout_seed, max_rounds=1
        )
        self.track_length_m = float(self.env.track.length_m)
        self.round_length_m = (
            self.track_length_m
            if self.plan.round_length_m is None
            else min(float(self.plan.round_length_m), self.track_length_m)
        )
        self._rows: list[list[float]] = []
        self._step = 0
        self._running = False
        self._info: dict[str, Any] = {}
        self.round = self.next_round
        lay = self.env.layout
        self._obstacles = np.column_stack([lay.stations_m, lay.track_positions_m])

    @property
    def finished(self) -> bool:
        return self.next_round > self.plan.total_rounds

    @property
    def running(self) -> bool:
        return self._running

    def start_round(self) -> dict[str, Any]:
        """Put the car on the start line for the next round; returns its first state."""
        if self.finished:
            raise RuntimeError("the session is over: every round is driven")
        _, info = self.env.reset()
        self.round = self.next_round
        self._step = 0
        self._rows = [sample_row(info, 0)]
        self._info = info
        self._running = True
        return self.state()

    def step(self, steering: float, torque: float) -> RoundEnd | None:
        """One 10 Hz step with the person's controls (clipped to [-1, 1])."""
        if not self._running:
            raise RuntimeError("no round is running: call start_round() first")
        act = np.clip(np.nan_to_num([steering, torque]), -1.0, 1.0)
        _, _, terminated, truncated, info = self.env.step(act)
        self._step += 1
        self._info = info
        self._rows.append(sample_row(info, self._step))
        if terminated:
            return self._end(completed=False, reason=str(info["end_reason"]))
        if truncated or info["s"] >= self.round_length_m:
            return self._end(completed=True, reason="completed")
        return None

    def abandon(self) -> None:
        """The connection dropped mid-round: the unfinished round is never stored."""
        self._running = False
        self._rows = []

    def _end(self, completed: bool, reason: str) -> RoundEnd:
        self._running = False
        data = np.asarray(self._rows, dtype=np.float64)
        samples = {c: data[:, i].copy() for i, c in enumerate(COLUMNS)}
        round_no = self.round
        practice = self.plan.is_practice(round_no) or not completed
        meta = {
            "session": self.session_key,
            "input": "browser",
            "round_length_m": f"{self.round_length_m:.1f}",
            "practice_rounds": str(self.plan.practice_rounds),
            "rounds": str(self.plan.rounds),
        }
        if completed:
            meta["completed"] = "true"
        else:
            self.attempts[round_no] = self.attempts.get(round_no, 0) + 1
            meta["attempt_of"] = str(round_no)
            meta["attempt"] = str(self.attempts[round_no])
            meta["end_reason"] = reason
        drive = Drive(
            track=self.plan.track,
            layout=self.plan.layout,
            layout_seed=self.env.layout.seed,
            driver=self.participant,
            source="person",
            round=round_no,
            practice=practice,
            samples=samples,
            meta=meta,
        )
        if completed:
            self.next_round = round_no + 1
        self._rows = []
        return RoundEnd(
            round=round_no,
            practice=practice,
            completed=completed,
            reason=reason,
            drive=drive,
            next_round=None if self.finished else self.next_round,
        )

    def near(self) -> list[dict[str, float]]:
        """Barricades near the car: their distance ahead along the road (m) and lane D."""
        s = float(self._info.get("station_in_lap", 0.0))
        L = self.track_length_m
        ahead = (self._obstacles[:, 0] - s + NEAR_BEHIND_M) % L - NEAR_BEHIND_M
        sel = ahead <= NEAR_AHEAD_M
        order = np.argsort(ahead[sel])
        return [
            {"ahead_m": round(float(a), 1), "D_m": float(d)}
            for a, d in zip(ahead[sel][order][:4], self._obstacles[sel, 1][order][:4], strict=True)
        ]

    def state(self) -> dict[str, Any]:
        i = self._info
        return {
            "t": self._step / SAMPLE_RATE_HZ,
            "x": i["x"],
            "y": i["y"],
            "heading_rad": i["heading"],
            "speed_kmh": i["V"],
            "s": i["s"],
            "D": i["D"],
            "lap": int(i["lap"]),
            "steering": i["steering"],
            "torque": i["torque"],
            "round": self.round,
            "practice": self.plan.is_practice(self.round),
            "progress": min(max(i["s"] / self.round_length_m, 0.0), 1.0),
            "near": self.near(),
        }
