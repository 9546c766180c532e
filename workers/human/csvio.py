"""CSV export and import of drives.

One file holds any number of rounds, one sample per line. The header is fixed:

    driver,source,track,layout,layout_seed,round,practice,t_s,s_m,lap,x_m,y_m,
    heading_rad,D_m,V_kmh,steering,torque

Units are in the column names: t_s seconds since the round's start, s_m the station
along the centerline in metres (cumulative over laps), lap the lap index, x_m/y_m world
position (m), heading_rad world heading, D_m signed track position (m, right lane
positive, [-6, 6]), V_kmh speed (km/h, at most 100), steering and torque scaled to
[-1, 1]. practice is 0 or 1; layout_seed is empty for fixed layouts. Floats are written
with 17 significant digits, so a round trip is exact.

Import checks everything before it returns anything (a refused file yields no drive):
the header, numbers (no NaN), time increasing within a round at about 10 Hz, D on the
road, V within the speed cap, steering and torque within [-1, 1], a known track and
layout, and positions that lie where the station and D say on that track.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from workers.errors import UserError
from workers.human.drive import COLUMNS, SAMPLE_RATE_HZ, SOURCES, Drive
from workers.sim.car import MAX_SPEED_KMH
from workers.sim.track import HALF_ROAD_M

META_COLUMNS = ("driver", "source", "track", "layout", "layout_seed", "round", "practice")
HEADER = (*META_COLUMNS, *COLUMNS)
RATE_TOLERANCE = 0.2  # median sampling interval within 20 % of 0.1 s
MAX_GAP_S = 0.5  # no hole longer than this inside a round
SPEED_TOLERANCE_KMH = 0.5
POSITION_TOLERANCE_M = 0.5  # x, y against (s, D) on the track


class CSVFormatError(UserError):
    """A refused file: the message names the line and the problem."""


def write_drives(drives: Iterable[Drive], path: str | Path | None = None) -> str:
    """Write drives to `path` (or return the text when path is None)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(HEADER)
    for d in drives:
        seed = "" if d.layout_seed is None else d.layout_seed
        meta = [d.driver, d.source, d.track, d.layout, seed, d.round, int(d.practice)]
        cols = [d.samples[c] for c in COLUMNS]
        for i in range(len(d)):
            w.writerow(meta + [_fmt(c, col[i]) for c, col in zip(COLUMNS, cols, strict=True)])
    text = buf.getvalue()
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(text)
    return text


def _fmt(column: str, value: float) -> str:
    if column == "lap":
        return str(int(value))
    return repr(float(value))


def read_drives(source: str | Path, *, text: str | None = None) -> list[Drive]:
    """Drives from a CSV file, a folder of CSV files, or `text` (source names it)."""
    if text is None:
        path = Path(source)
        if path.is_dir():
            files = sorted(path.glob("*.csv"))
            if not files:
                raise CSVFormatError(f"{path}: no .csv files in this folder")
            return [d for f in files for d in read_drives(f)]
        if not path.exists():
            raise CSVFormatError(f"{path}: no such file")
        text = path.read_text()
    return parse_drives(text, str(source))


def parse_drives(text: str, name: str = "<csv>") -> list[Drive]:
    from workers.sim import LAYOUTS, TRACKS

    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        raise CSVFormatError(f"{name}: the file is empty; expected the header {','.join(HEADER)}")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in HEADER if c not in header]
    unknown = [c for c in header if c not in HEADER]
    if missing or unknown:
        parts = []
        if missing:
            parts.append(f"missing columns {missing}")
        if unknown:
            parts.append(f"unknown columns {unknown}")
        raise CSVFormatError(f"{name} line 1: {'; '.join(parts)}; the header is {','.join(HEADER)}")
    idx = {c: header.index(c) for c in HEADER}
    groups: dict[tuple, list[tuple[int, list[float]]]] = {}
    for lineno, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != len(header):
            raise CSVFormatError(f"{name} line {lineno}: {len(row)} fields, expected {len(header)}")
        key = _meta_key(row, idx, name, lineno, TRACKS, LAYOUTS)
        values = []
        for c in COLUMNS:
            try:
                v = float(row[idx[c]])
            except ValueError:
                raise CSVFormatError(
                    f"{name} line {lineno}: column {c} is not a number: {row[idx[c]]!r}"
                ) from None
            if not np.isfinite(v):
                raise CSVFormatError(f"{name} line {lineno}: column {c} is {row[idx[c]]}")
            values.append(v)
        _check_ranges(dict(zip(COLUMNS, values, strict=True)), name, lineno)
        groups.setdefault(key, []).append((lineno, values))
    if not groups:
        raise CSVFormatError(f"{name}: no samples after the header")
    drives = [_build(key, items, name) for key, items in groups.items()]
    return drives


def _meta_key(row, idx, name, lineno, tracks, layouts) -> tuple:
    driver = row[idx["driver"]].strip()
    source = row[idx["source"]].strip()
    track = row[idx["track"]].strip()
    layout = row[idx["layout"]].strip()
    if not driver:
        raise CSVFormatError(f"{name} line {lineno}: driver is empty")
    if source not in SOURCES:
        raise CSVFormatError(
            f"{name} line {lineno}: source {source!r} is not one of {', '.join(SOURCES)}"
        )
    if track not in tracks:
        raise CSVFormatError(
            f"{name} line {lineno}: track {track!r} does not exist; "
            f"choose one of {', '.join(tracks)}"
        )
    if layout not in layouts:
        raise CSVFormatError(
            f"{name} line {lineno}: layout {layout!r} does not exist; "
            f"choose one of {', '.join(layouts)}"
        )
    seed_text = row[idx["layout_seed"]].strip()
    try:
        seed = int(seed_text) if seed_text else None
        rnd = int(row[idx["round"]])
        practice = row[idx["practice"]].strip()
        if practice not in ("0", "1"):
            raise ValueError
    except ValueError:
        raise CSVFormatError(
            f"{name} line {lineno}: layout_seed and round must be integers, practice 0 or 1"
        ) from None
    return driver, source, track, layout, seed, rnd, practice == "1"


def _check_ranges(v: dict[str, float], name: str, lineno: int) -> None:
    if abs(v["D_m"]) > HALF_ROAD_M:
        raise CSVFormatError(
            f"{name} line {lineno}: D_m {v['D_m']} is off the road (must be within ±{HALF_ROAD_M})"
        )
    if not 0.0 <= v["V_kmh"] <= MAX_SPEED_KMH + SPEED_TOLERANCE_KMH:
        raise CSVFormatError(
            f"{name} line {lineno}: V_kmh {v['V_kmh']} is outside 0-{MAX_SPEED_KMH:.0f} km/h"
        )
    for c in ("steering", "torque"):
        if abs(v[c]) > 1.0:
            raise CSVFormatError(f"{name} line {lineno}: {c} {v[c]} is outside [-1, 1]")


def _build(key: tuple, items: list[tuple[int, list[float]]], name: str) -> Drive:
    from workers.sim import get_track

    driver, source, track, layout, seed, rnd, practice = key
    lines = np.array([ln for ln, _ in items])
    data = np.array([vals for _, vals in items])
    samples = {c: data[:, i].copy() for i, c in enumerate(COLUMNS)}
    where = f"{name} (driver {driver}, round {rnd})"
    if len(lines) < 2:
        raise CSVFormatError(f"{where} line {lines[0]}: a round needs at least 2 samples")
    dt = np.diff(samples["t_s"])
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        raise CSVFormatError(f"{name} line {lines[bad[0] + 1]}: time t_s does not increase")
    median = float(np.median(dt))
    if abs(median * SAMPLE_RATE_HZ - 1.0) > RATE_TOLERANCE:
        raise CSVFormatError(
            f"{where} line {lines[1]}: sampling interval {median:.3f} s is far from "
            f"{1 / SAMPLE_RATE_HZ:.1f} s (drives are recorded at {SAMPLE_RATE_HZ:.0f} Hz)"
        )
    gap = np.flatnonzero(dt > MAX_GAP_S)
    if gap.size:
        raise CSVFormatError(
            f"{name} line {lines[gap[0] + 1]}: a gap of {dt[gap[0]]:.2f} s in t_s "
            f"(more than {MAX_GAP_S} s between samples)"
        )
    t = get_track(track)
    for i in range(len(lines)):
        x, y, _ = t.pose(samples["s_m"][i], samples["D_m"][i])
        off = float(np.hypot(x - samples["x_m"][i], y - samples["y_m"][i]))
        if off > POSITION_TOLERANCE_M:
            raise CSVFormatError(
                f"{name} line {lines[i]}: x_m, y_m lie {off:.1f} m from where s_m and D_m "
                f"put the car on track {track}"
            )
    return Drive(track, layout, driver, source, rnd, samples, practice, seed)
