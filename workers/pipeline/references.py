"""The reference drivers of the scorecard: every human-likeness number gets a scale.

All are synthetic data (the synthetic driver model of `workers.human`, the scripted
baseline, two static traces), scored by exactly the code that scores the agent:

- `expert-heldout`: a new session of the expert's profile with a seed never used for the
  fit (`HELDOUT_SEED_OFFSET`); what a human-like agent should look like;
- `participant`: the other participants of the expert's session (participant-3 and -4 are
  the unsteady ones);
- `baseline`: the scripted lane keeper of `workers.human.baseline` (imitates nobody);
- `static`: constant lane (D = +3 m, the expert's mean speed profile) and constant speed
  (the expert's mean speed, the expert's mean track position profile).

The C2ST judge compares every driver with a second held-out expert session (the judge's
reference), relative to the expert's fit session at the same stations.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from workers.errors import UserError

if TYPE_CHECKING:
    from workers.gp.driver import DriverGP
    from workers.human.drive import Drive

KINDS = ("agent", "expert-heldout", "participant", "baseline", "static")
HELDOUT_SEED_OFFSET = 1000  # held-out sessions: expert_seed + 1000 (scored), + 1001 (judge)
STATIC_LANE_D_M = 3.0
SAMPLE_HZ = 10.0


@dataclass
class DriverRun:
    """One driver's rounds as per-step arrays, with how the driving ended."""

    driver: str
    kind: str
    station_in_lap: np.ndarray
    round_ids: np.ndarray
    D: np.ndarray
    V: np.ndarray
    steering: np.ndarray | None = None
    torque: np.ndarray | None = None
    collisions: int = 0
    rounds_completed: int = 0
    synthetic: bool = True
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise UserError(f"unknown driver kind {self.kind!r}; one of {', '.join(KINDS)}")

    def channels(self) -> dict[str, np.ndarray]:
        out = {"D": self.D, "V": self.V}
        if self.steering is not None and self.torque is not None:
            out.update(steering=self.steering, torque=self.torque)
        return out

    def arrays(self, prefix: str) -> dict[str, np.ndarray]:
        """For npz storage (see `from_arrays`)."""
        out = {f"{prefix}{k}": np.asarray(v) for k, v in self.channels().items()}
        out[f"{prefix}station_in_lap"] = self.station_in_lap
        out[f"{prefix}round_ids"] = self.round_ids
        return out

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], prefix: str, driver: str,
                    kind: str) -> DriverRun:  # fmt: skip
        get = arrays.get
        return cls(
            driver=driver, kind=kind,
            station_in_lap=arrays[f"{prefix}station_in_lap"],
            round_ids=arrays[f"{prefix}round_ids"],
            D=arrays[f"{prefix}D"], V=arrays[f"{prefix}V"],
            steering=get(f"{prefix}steering"), torque=get(f"{prefix}torque"),
        )  # fmt: skip


def run_from_drives(
    drives: list[Drive], kind: str, track_length_m: float, max_rounds: int | None = None
) -> DriverRun:
    """A driver's recorded (non-practice) drives as a DriverRun, one round id per drive."""
    used = [d for d in drives if not d.practice][:max_rounds]
    if not used:
        raise UserError("no recorded drives to score")
    cat = lambda col: np.concatenate([d[col] for d in used])  # noqa: E731
    ids = np.concatenate([np.full(len(d), i) for i, d in enumerate(used)])
    ended = [d.meta.get("end_reason", "") for d in used]
    return DriverRun(
        driver=used[0].driver,
        kind=kind,
        station_in_lap=np.concatenate([d.station_in_lap(track_length_m) for d in used]),
        round_ids=ids,
        D=cat("D_m"), V=cat("V_kmh"), steering=cat("steering"), torque=cat("torque"),
        collisions=sum(e == "collision" for e in ended),
        rounds_completed=sum(not e for e in ended),
        synthetic=all(d.source == "synthetic" for d in used),
    )  # fmt: skip


def run_from_trace(
    trace: dict[str, np.ndarray], attempt: np.ndarray, driver: str, collisions: int,
    rounds_completed: int, kind: str = "agent",
) -> DriverRun:  # fmt: skip
    """An evaluation trace (`workers.rl.evaluate.drive`) as a DriverRun."""
    from workers.rl.evaluate import round_ids

    ids = round_ids(trace, attempt) if len(trace["s"]) else np.zeros(0, np.int64)
    return DriverRun(
        driver=driver, kind=kind, station_in_lap=trace["station_in_lap"], round_ids=ids,
        D=trace["D"], V=trace["V"], steering=trace["steering"], torque=trace["torque"],
        collisions=collisions, rounds_completed=rounds_completed, synthetic=False,
    )  # fmt: skip


def static_runs(expert_gp: DriverGP, rounds: int) -> list[DriverRun]:
    """Constant lane and constant speed, `rounds` identical rounds sampled at 10 Hz."""
    d_fit, v_fit = expert_gp.D_, expert_gp.V_
    grid = np.asarray(v_fit.grid_s_m_)
    length = float(v_fit.track_length_m)
    mean_v = float(np.mean(v_fit.mean_))

    def sampled(speed_of_s: Any) -> np.ndarray:
        s, out = 0.0, []
        while s < length:
            out.append(s)
            s += float(speed_of_s(s)) / 3.6 / SAMPLE_HZ
        return np.array(out)

    runs = []
    lane_s = sampled(lambda s: np.interp(s, grid, v_fit.mean_, period=length))
    speed_s = sampled(lambda s: mean_v)
    for name, s1, d_of, v_of in (
        ("constant lane (D = +3 m)", lane_s, lambda s: np.full(s.shape, STATIC_LANE_D_M),
         lambda s: np.interp(s, grid, v_fit.mean_, period=length)),
        (f"constant speed (V = {mean_v:.1f} km/h)", speed_s,
         lambda s: np.interp(s, grid, d_fit.mean_, period=length),
         lambda s: np.full(s.shape, mean_v)),
    ):  # fmt: skip
        s_all = np.tile(s1, rounds)
        runs.append(
            DriverRun(
                driver=name,
                kind="static",
                station_in_lap=s_all,
                round_ids=np.repeat(np.arange(rounds), s1.size),
                D=d_of(s_all),
                V=v_of(s_all),
                rounds_completed=rounds,
            )
        )
    return runs


@dataclass
class ReferenceSet:
    """What scoring needs: the expert's fit session, the judge's reference, the drivers."""

    expert_fit: DriverRun  # the rounds the expert GP was fitted to
    judge_reference: DriverRun  # a second held-out expert session
    drivers: list[DriverRun]  # the reference drivers to score (no agent)
    expert_drives: list[Drive]


def build_references(
    track: str = "paper", layout: str = "paper17", layout_seed: int | None = None,
    expert_seed: int = 0, rounds: int = 7, progress: Any = None,
) -> ReferenceSet:  # fmt: skip
    """Drive every reference driver (minutes on a 2-core machine: cache the result)."""
    import workers.sim as sim
    from workers.human.baseline import drive_baseline
    from workers.human.expert import select_expert
    from workers.human.profiles import DEFAULT_PROFILES
    from workers.human.synth import default_session, record_session, synthesize

    def say(frac: float, text: str) -> None:
        if progress is not None:
            progress(frac, text)

    length = sim.get_track(track).length_m
    say(0.0, "synthetic participants driving")
    if (track, layout, layout_seed) == ("paper", "paper17", None):
        session = default_session(expert_seed)  # the same drives, cached per process
    else:
        session = synthesize(track=track, layout=layout, layout_seed=layout_seed, seed=expert_seed)
    choice = select_expert(session)
    profile = next(p for p in DEFAULT_PROFILES if p.name == choice.driver)
    expert = [d for d in session if d.driver == choice.driver and not d.practice]
    drivers: list[DriverRun] = []
    say(0.5, "held-out expert sessions driving")
    held = record_session(profile, track, layout, layout_seed, rounds=rounds,
                          seed=expert_seed + HELDOUT_SEED_OFFSET)  # fmt: skip
    run = run_from_drives(held, "expert-heldout", length)
    run.driver = f"{choice.driver} (held-out session)"
    drivers.append(run)
    judge = record_session(profile, track, layout, layout_seed, rounds=8,
                           seed=expert_seed + HELDOUT_SEED_OFFSET + 1)  # fmt: skip
    for p in DEFAULT_PROFILES:
        if p.name == choice.driver:
            continue
        drives = [d for d in session if d.driver == p.name]
        drivers.append(run_from_drives(drives, "participant", length, max_rounds=rounds))
    say(0.8, "baseline driving")
    drivers.append(run_from_drives(drive_baseline(track, layout, layout_seed, rounds),
                                   "baseline", length))  # fmt: skip
    say(1.0, "references driven")
    return ReferenceSet(
        expert_fit=run_from_drives(expert, "expert-heldout", length),
        judge_reference=run_from_drives(judge, "expert-heldout", length),
        drivers=drivers,
        expert_drives=expert,
    )
