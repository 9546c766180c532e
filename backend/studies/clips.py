"""Building a study's clips from drives, before it opens.

Every clip of a study is a payload of the same shape, fields, sampling and size: the
geometry of its stretch (the same bytes for a human and an agent clip of that stretch), and
the car's poses at `CLIP_RATE_HZ`, quantised to fixed-width integers and base64-encoded,
then padded to one common length. Only the motion differs. Clips and items get random
public ids, and rows are written in a shuffled order so that no id or row order follows
the truth.
"""

from __future__ import annotations

import base64
import functools
import json
import math
import random
import secrets
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from sqlalchemy import delete, select
from sqlalchemy.orm import Session

from db.models import Drive, Evaluation, Job, Layout, Track, utcnow
from db.store import unpack_samples
from db.studies import Study, StudyClip, StudyItem

CLIP_RATE_HZ = 10.0
# An automatic stretch starts this far before its barricade, so the car arrives at speed.
LEAD_IN_M = 120.0
STRETCH_LENGTH_M = 200.0
# Road drawn behind the start and ahead of it: enough for the clip at this speed.
GEOMETRY_BEHIND_M = 40.0
GEOMETRY_SPEED_MS = 45.0
# The car must get this far past the stretch's first barricade within the clip.
PASS_MARGIN_M = 5.0
# Every payload of a study is padded up to a multiple of this.
PAYLOAD_QUANTUM_BYTES = 1024
PAYLOAD_VERSION = 1
# Fixed-point scales of the encoded x, y, heading, speed: mm, mm, 1e-4 rad, 0.01 km/h (int32).
POSE_SCALES = np.array((1000.0, 1000.0, 10_000.0, 100.0))
PUBLIC_ID_BYTES = 12


class BuildError(ValueError):
    """A study that cannot be built; `field` names the input at fault (for a 422)."""

    def __init__(self, field_name: str, message: str) -> None:
        super().__init__(message)
        self.field = field_name


@dataclass
class Source:
    drive_id: int
    truth: str  # person | synthetic | agent
    agent: str  # "" for a human drive
    samples: dict[str, np.ndarray]


@dataclass
class Place:
    track: str
    layout: str
    layout_seed: int | None
    length_m: float


@dataclass
class Plan:
    place: Place
    humans: list[Source]
    agents: dict[str, list[Source]]
    stretches: list[float]
    notes: list[str] = field(default_factory=list)


def public_id() -> str:
    return secrets.token_urlsafe(PUBLIC_ID_BYTES)


def _place_of(session: Session, drive: Drive) -> Place:
    layout = session.get(Layout, drive.layout_id)
    assert layout is not None
    track = session.get(Track, layout.track_id)
    assert track is not None
    from workers.sim.layouts import SEEDED_LAYOUTS

    seed = layout.seed if layout.name in SEEDED_LAYOUTS else None
    return Place(track.name, layout.name, seed, float(track.length_m))


def resolve_inputs(session: Session, config: dict[str, Any]) -> tuple[list[int], list[int]]:
    """Human drive ids and agent evaluation ids; job ids (the seed's) resolve to their results."""
    human_ids = list(config.get("human_drive_ids") or [])
    if config.get("human_job_id") is not None:
        job = session.get(Job, int(config["human_job_id"]))
        if job is None or job.status != "succeeded":
            raise BuildError("human_drive_ids", "the demos job has not succeeded")
        first, last = job.result.get("drive_ids", [0, -1])
        rows = session.scalars(
            select(Drive.id).where(
                Drive.id.between(first, last), Drive.practice.is_(False), Drive.source != "agent"
            )
        )
        human_ids += list(rows)
    eval_ids = list(config.get("evaluation_ids") or [])
    for job_id in config.get("evaluation_job_ids") or []:
        ev = session.scalar(select(Evaluation.id).where(Evaluation.job_id == int(job_id)))
        if ev is None:
            raise BuildError("evaluation_ids", f"evaluation job {job_id} has no evaluation yet")
        eval_ids.append(ev)
    return human_ids, eval_ids


def plan_study(session: Session, config: dict[str, Any], clip_length_s: float) -> Plan:
    """Check the inputs (same track and layout, human and agent drives, barricaded stretches)."""
    human_ids, eval_ids = resolve_inputs(session, config)
    if not human_ids:
        raise BuildError("human_drive_ids", "choose at least one human drive")
    if not eval_ids:
        raise BuildError("evaluation_ids", "choose at least one agent evaluation")
    rows = session.scalars(select(Drive).where(Drive.id.in_(human_ids)).order_by(Drive.id)).all()
    missing = sorted(set(human_ids) - {d.id for d in rows})
    if missing:
        raise BuildError("human_drive_ids", f"no drive with id {missing[0]}")
    humans: list[Source] = []
    place: Place | None = None
    for d in rows:
        if d.source not in ("person", "synthetic"):
            raise BuildError(
                "human_drive_ids", f"drive {d.id} is a {d.source} drive, not a person's"
            )
        p = _place_of(session, d)
        place = place or p
        if (p.track, p.layout, p.layout_seed) != (place.track, place.layout, place.layout_seed):
            raise BuildError("human_drive_ids", "all drives must be on one track and layout")
        humans.append(Source(d.id, d.source, "", unpack_samples(d.samples)))
    assert place is not None
    agents: dict[str, list[Source]] = {}
    for ev_id in eval_ids:
        ev = session.get(Evaluation, ev_id)
        if ev is None:
            raise BuildError("evaluation_ids", f"no evaluation with id {ev_id}")
        label = f"run {ev.run_id} / evaluation {ev.id}"
        drives = session.scalars(
            select(Drive).where(Drive.evaluation_id == ev.id).order_by(Drive.id)
        ).all()
        if not drives:
            raise BuildError("evaluation_ids", f"evaluation {ev_id} stored no drives")
        for d in drives:
            p = _place_of(session, d)
            if (p.track, p.layout, p.layout_seed) != (place.track, place.layout, place.layout_seed):
                raise BuildError(
                    "evaluation_ids",
                    f"evaluation {ev_id} drove {p.track}/{p.layout}, the humans "
                    f"{place.track}/{place.layout}: the stretches must be the same",
                )
        agents[label] = [Source(d.id, "agent", label, unpack_samples(d.samples)) for d in drives]
    obstacles = _obstacle_stations(place)
    stretches = config.get("stretches_m")
    if stretches:
        for k, start in enumerate(stretches):
            if not _has_barricade(obstacles, float(start), place.length_m):
                raise BuildError(
                    "stretches_m",
                    f"stretch {k} ({start} m to {start + STRETCH_LENGTH_M:.0f} m) holds no "
                    "barricade",
                )
        starts = [float(s) for s in stretches]
    else:
        starts = auto_stretches(obstacles, place.length_m, clip_length_s)
        if not starts:
            raise BuildError("stretches_m", f"layout {place.layout} has no barricade")
    return Plan(place, humans, agents, starts)


def _obstacle_stations(place: Place) -> list[float]:
    from workers.sim.layouts import get_layout

    return sorted(
        float(o.station_m)
        for o in get_layout(place.layout, place.track, place.layout_seed).obstacles
    )


def _has_barricade(obstacles: list[float], start_m: float, length_m: float) -> bool:
    return any(0.0 <= (o - start_m) % length_m <= STRETCH_LENGTH_M for o in obstacles)


def _first_barricade(obstacles: list[float], start_m: float, length_m: float) -> float:
    return min(
        (o - start_m) % length_m for o in obstacles if (o - start_m) % length_m <= STRETCH_LENGTH_M
    )


def auto_stretches(
    obstacles: list[float], track_length_m: float, clip_length_s: float
) -> list[float]:
    """Starts LEAD_IN_M before barricades, not overlapping, clear of the start line."""
    reach = clip_length_s * GEOMETRY_SPEED_MS
    out: list[float] = []
    for o in obstacles:
        start = o - LEAD_IN_M
        if start < 50.0 or start + reach > track_length_m:
            continue
        if out and start < out[-1] + STRETCH_LENGTH_M:
            continue
        out.append(start)
    return out


def cut_poses(
    samples: dict[str, np.ndarray], start_m: float, track_length_m: float, n: int
) -> np.ndarray | None:
    """(n, 4) poses x, y, heading, speed at CLIP_RATE_HZ from the first crossing of start_m.

    None when the drive does not reach the stretch or ends before the clip does.
    """
    s, t = samples["s_m"], samples["t_s"]
    if len(s) < 2:
        return None
    k = math.ceil((s[0] - start_m) / track_length_m) if s[0] > start_m else 0
    target = start_m + k * track_length_m
    idx = int(np.searchsorted(s, target))
    if idx == 0 or idx >= len(s) or s[idx] <= s[idx - 1]:
        return None
    w = (target - s[idx - 1]) / (s[idx] - s[idx - 1])
    t0 = t[idx - 1] + w * (t[idx] - t[idx - 1])
    grid = t0 + np.arange(n) / CLIP_RATE_HZ
    if grid[-1] > t[-1]:
        return None
    heading = np.unwrap(samples["heading_rad"])
    cols = [samples["x_m"], samples["y_m"], heading, samples["V_kmh"]]
    out = np.stack([np.interp(grid, t, c) for c in cols], axis=1)
    out_s = np.interp(grid, t, s)
    out = np.concatenate([out, (out_s - target)[:, None]], axis=1)
    return out


def encode_poses(poses: np.ndarray) -> str:
    """Fixed-point int32 (little-endian, row-major x, y, heading, speed): a fixed length."""
    scaled = np.round(poses[:, :4] * POSE_SCALES)
    return base64.b64encode(scaled.astype("<i4").tobytes()).decode("ascii")


def decode_poses(text: str, n: int) -> np.ndarray:
    raw = np.frombuffer(base64.b64decode(text), dtype="<i4").reshape(n, 4).astype(np.float64)
    return raw / POSE_SCALES


def cut_geometry(geometry: dict[str, Any], start_m: float, ahead_m: float) -> dict[str, Any]:
    """The geometry's lines from GEOMETRY_BEHIND_M before start_m to ahead_m after it (open)."""
    step = float(geometry["step_m"])
    n = len(geometry["centerline"])
    i0 = math.floor((start_m - GEOMETRY_BEHIND_M) / step)
    m = math.ceil((GEOMETRY_BEHIND_M + ahead_m) / step) + 1
    idx = [(i0 + j) % n for j in range(min(m, n))]
    lo, hi = start_m - GEOMETRY_BEHIND_M, start_m + ahead_m
    length = float(geometry["length_m"])

    def inside(station: float) -> bool:
        return (station - lo) % length <= hi - lo

    return {
        "format_version": geometry["format_version"],
        "units": "m",
        "lane_width_m": geometry["lane_width_m"],
        "step_m": step,
        "stations_m": [round((i0 + j) * step, 4) for j in range(len(idx))],
        **{
            key: [geometry[key][i] for i in idx]
            for key in ("centerline", "headings_rad", "lane_divider", "right_edge", "left_edge")
        },
        "obstacles": [
            {"polygon": o["polygon"]} for o in geometry["obstacles"] if inside(o["station_m"])
        ],
    }


def _payload(geometry_json: str, poses_b64: str, n: int, length_s: float, pad: int) -> bytes:
    head = (
        f'{{"v":{PAYLOAD_VERSION},"rate_hz":{CLIP_RATE_HZ:g},"length_s":{length_s:g},"n":{n},'
        f'"geometry":{geometry_json},"poses":"{poses_b64}","pad":"'
    )
    return (head + "0" * pad + '"}').encode("ascii")


@dataclass
class BuiltClip:
    source: Source
    stretch: int
    poses_b64: str
    public_id: str = field(default_factory=public_id)
    row: StudyClip | None = None


@functools.lru_cache(maxsize=8)
def _geometry(track: str, layout: str, layout_seed: int | None) -> dict[str, Any]:
    # Half a second to build and the same every time; callers only read it.
    from workers.sim.export import geometry_dict

    return geometry_dict(track, layout, layout_seed)


def build_clips(session: Session, study: Study) -> dict[str, Any]:
    """(Re)build the clips and items of `study` inside the caller's transaction.

    Marks the study ready (and opens it when it was made to open once built); raises
    BuildError for inputs that cannot make a clip.
    """
    n_samples = round(study.clip_length_s * CLIP_RATE_HZ)
    plan = plan_study(session, study.config, study.clip_length_s)
    rng = random.Random(secrets.randbits(64))
    obstacles = _obstacle_stations(plan.place)
    length = plan.place.length_m

    def eligible(sources: list[Source], start: float) -> list[tuple[Source, np.ndarray]]:
        first = _first_barricade(obstacles, start, length)
        out = []
        for src in sources:
            poses = cut_poses(src.samples, start, length, n_samples)
            if poses is not None and poses[-1, 4] >= first + PASS_MARGIN_M:
                out.append((src, poses))
        rng.shuffle(out)
        return out

    human_pool = {k: eligible(plan.humans, s) for k, s in enumerate(plan.stretches)}
    agent_pool = {
        (a, k): eligible(srcs, s)
        for a, srcs in plan.agents.items()
        for k, s in enumerate(plan.stretches)
    }
    used_h = dict.fromkeys(human_pool, 0)
    used_a = dict.fromkeys(agent_pool, 0)
    per_slot = 2 if study.mode == "single" else 1
    slots_wanted = max(1, study.n_clips // per_slot)
    slots: list[tuple[str, int]] = []
    keys = list(agent_pool)
    while len(slots) < slots_wanted:
        progressed = False
        for a, k in keys:
            if len(slots) >= slots_wanted:
                break
            if used_h[k] < len(human_pool[k]) and used_a[(a, k)] < len(agent_pool[(a, k)]):
                slots.append((a, k))
                used_h[k] += 1
                used_a[(a, k)] += 1
                progressed = True
        if not progressed:
            break
    if not slots:
        raise BuildError(
            "stretches_m",
            "no stretch is driven through by both a human and an agent drive for "
            f"{study.clip_length_s:g} s past its barricade",
        )
    geometry = _geometry(plan.place.track, plan.place.layout, plan.place.layout_seed)
    ahead = study.clip_length_s * GEOMETRY_SPEED_MS
    geo_json = {
        k: json.dumps(cut_geometry(geometry, s, ahead), separators=(",", ":"))
        for k, s in enumerate(plan.stretches)
    }
    count_h = dict.fromkeys(human_pool, 0)
    count_a = dict.fromkeys(agent_pool, 0)
    pairs: list[tuple[BuiltClip, BuiltClip]] = []
    for a, k in slots:
        h_src, h_poses = human_pool[k][count_h[k]]
        a_src, a_poses = agent_pool[(a, k)][count_a[(a, k)]]
        count_h[k] += 1
        count_a[(a, k)] += 1
        pairs.append(
            (
                BuiltClip(h_src, k, encode_poses(h_poses)),
                BuiltClip(a_src, k, encode_poses(a_poses)),
            )
        )
    clips = [c for p in pairs for c in p]
    sizes = [
        len(_payload(geo_json[c.stretch], c.poses_b64, n_samples, study.clip_length_s, 0))
        for c in clips
    ]
    target = math.ceil(max(sizes) / PAYLOAD_QUANTUM_BYTES) * PAYLOAD_QUANTUM_BYTES

    session.execute(delete(StudyItem).where(StudyItem.study_id == study.id))
    session.execute(delete(StudyClip).where(StudyClip.study_id == study.id))
    order = list(range(len(clips)))
    rng.shuffle(order)
    for i in order:
        c, size = clips[i], sizes[i]
        body = _payload(
            geo_json[c.stretch], c.poses_b64, n_samples, study.clip_length_s, target - size
        )
        c.row = StudyClip(
            study_id=study.id,
            public_id=c.public_id,
            truth=c.source.truth,
            agent=c.source.agent,
            drive_id=c.source.drive_id,
            stretch=c.stretch,
            payload=body,
            # Random, not a hash of the bytes: the same drive in another study gets another.
            etag=secrets.token_hex(16),
        )
        session.add(c.row)
    session.flush()
    items: list[StudyItem] = []
    if study.mode == "single":
        for c in clips:
            assert c.row is not None
            items.append(
                StudyItem(
                    study_id=study.id,
                    public_id=public_id(),
                    clip_a_id=c.row.id,
                    truth=c.source.truth,
                    agent=c.source.agent or pair_agent(pairs, c),
                    stretch=c.stretch,
                )
            )
    else:
        # Balanced sides: half the pairs show the human on the left, in a random order.
        sides = ["a" if j % 2 == 0 else "b" for j in range(len(pairs))]
        rng.shuffle(sides)
        for (h, ag), side in zip(pairs, sides, strict=True):
            assert h.row is not None and ag.row is not None
            left, right = (h, ag) if side == "a" else (ag, h)
            assert left.row is not None and right.row is not None
            items.append(
                StudyItem(
                    study_id=study.id,
                    public_id=public_id(),
                    clip_a_id=left.row.id,
                    clip_b_id=right.row.id,
                    truth=h.source.truth,
                    human_side=side,
                    agent=ag.source.agent,
                    stretch=h.stretch,
                )
            )
    rng.shuffle(items)
    session.add_all(items)
    notes = []
    lacking = [
        k
        for k in human_pool
        if not human_pool[k] or not any(agent_pool[(a, k)] for a in plan.agents)
    ]
    if lacking:
        notes.append(f"stretches {lacking} had no drive pair that passes the barricade")
    if len(slots) < slots_wanted:
        notes.append(f"only {len(slots) * per_slot} of {study.n_clips} clips: not enough drives")
    study.build_status = "ready"
    study.build_message = "; ".join(notes)
    study.config = {
        **study.config,
        "stretches_m": plan.stretches,
        "human_truths": sorted({c.source.truth for c, _ in pairs}),
        "place": {
            "track": plan.place.track,
            "layout": plan.place.layout,
            "layout_seed": plan.place.layout_seed,
        },
    }
    if study.open_when_built and study.status == "draft":
        study.status = "open"
        study.opened_at = utcnow()
    return {
        "study_id": study.id,
        "clips": len(clips),
        "items": len(items),
        "payload_bytes": target,
        "stretches": sorted({k for _, k in slots}),
        "message": study.build_message,
    }


def pair_agent(pairs: list[tuple[BuiltClip, BuiltClip]], clip: BuiltClip) -> str:
    """The agent a human clip was matched with (its slot), for the per-agent results."""
    for h, a in pairs:
        if h is clip:
            return a.source.agent
    return ""
