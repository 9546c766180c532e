"""Per barricade: did the agent pass it or hit it, how curved is the road there, how fast.

Computed from an evaluation's trace (`workers.rl.evaluate.drive`: per step the station `s`
counted from the attempt's start with laps, `x`, `y`, `V`, ..., and the attempt index)
and the layout. One row per encounter: a barricade counts once in every round that
reached it (a drive of 7 rounds meets each barricade up to 7 times).

- hit: the attempt ended in a collision and this is the barricade nearest to where the
  car stopped (a collision stops the car where it hit, `workers.sim.core`; only barricades
  collide, the road edge ends an episode as off-road);
- passed: the car's centre got `PASS_MARGIN_M` beyond the barricade's station, so its rear
  is clear of it;
- neither: the attempt ended otherwise (off the road, too slow, wrong way) beside it or
  less than `REACH_M` before it: the barricade was reached and not passed. Barricades
  further ahead of an attempt's end (and, after a collision, any other not passed) were
  never reached and are not counted as met; the attempt rows of `outcomes` count them
  (`barricades_ahead`), so that every barricade of an unfinished round is passed, hit,
  met or missed, and the share of the road's barricades passed does not flatter a drive
  that left the road early.

The local curvature is the largest |κ| within `CURVATURE_BEFORE_M` before the barricade
to `CURVATURE_AFTER_M` after it: the stretch where the car changes lanes to avoid it, so
a barricade just past a curve's exit counts as one in the curve.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any

import numpy as np

from workers.sim.car import CAR_LENGTH_M
from workers.sim.layouts import BARRICADE_LENGTH_M

PASS_MARGIN_M = CAR_LENGTH_M / 2 + BARRICADE_LENGTH_M / 2  # centre past: the rear is clear
REACH_M = 20.0  # an attempt ending closer than this before a barricade had reached it
CURVATURE_BEFORE_M = 50.0
CURVATURE_AFTER_M = 10.0
CURVATURE_STEP_M = 1.0
KEYS = ("index", "station_m", "track_position_m", "passed", "hit", "curvature_1pm",
        "speed_kmh", "round", "attempt")  # fmt: skip
ATTEMPT_KEYS = ("attempt", "reason", "station_m", "curvature_1pm", "speed_kmh",
                "barricades_ahead")  # fmt: skip


def local_curvature(track: Any, station_m: float) -> float:
    """Largest |κ| (1/m) from CURVATURE_BEFORE_M before the station to CURVATURE_AFTER_M
    after it."""
    s = np.arange(station_m - CURVATURE_BEFORE_M, station_m + CURVATURE_AFTER_M + 1e-9,
                  CURVATURE_STEP_M)  # fmt: skip
    return float(np.max(np.abs(track.curvature(s))))


def _start_of(s: np.ndarray, v_kmh: np.ndarray) -> float:
    """An attempt's start station when it is not known: one 10 Hz step before the first
    recorded one (drive() records steps, not the reset state)."""
    from workers.sim.car import DT_S

    return float(s[0] - v_kmh[0] / 3.6 * DT_S) if len(s) else 0.0


def barricade_outcomes(
    trace: dict[str, np.ndarray],
    attempt: np.ndarray,
    end_reasons: Sequence[str],
    layout: Any,
    *,
    starts_m: Sequence[float] | None = None,
) -> list[dict[str, Any]]:
    """The barricade rows of `outcomes`."""
    return outcomes(trace, attempt, end_reasons, layout, starts_m=starts_m)[0]


def outcomes(
    trace: dict[str, np.ndarray],
    attempt: np.ndarray,
    end_reasons: Sequence[str],
    layout: Any,
    *,
    starts_m: Sequence[float] | None = None,
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """(barricade rows, attempt rows) of an evaluation's trace.

    Barricade rows: one per barricade encounter (keys `KEYS`), in driving order. Attempt
    rows: one per attempt (keys `ATTEMPT_KEYS`), how and where it ended (station in the
    lap, the local curvature there as for a barricade, the speed) and `barricades_ahead`,
    the barricades of its round that it never reached because it ended first: an attempt
    that leaves the road after five barricades has passed all it met, not the road's.

    `end_reasons[k]`: how attempt k ended ("collision", "off_road", ..., or
    "rounds_completed"); `starts_m[k]`: its start station (default: estimated from the
    first step). `layout`: a `workers.sim` Layout (its track gives the curvature).
    """
    track = layout.track
    L = float(track.length_m)
    stations = np.asarray(layout.stations_m, dtype=np.float64)
    if len(attempt) == 0:
        return [], []
    positions = np.asarray(layout.track_positions_m, dtype=np.float64)
    centers = np.asarray(layout.centers, dtype=np.float64).reshape(-1, 2)
    curvature = [local_curvature(track, float(b)) for b in stations]
    s_all, v_all = np.asarray(trace["s"], np.float64), np.asarray(trace["V"], np.float64)
    rows: list[dict[str, Any]] = []
    ends: list[dict[str, Any]] = []
    rounds_before = 0
    for k in np.unique(attempt):
        sel = np.flatnonzero(attempt == k)
        s, v = s_all[sel], v_all[sel]
        start = float(starts_m[k]) if starts_m is not None else _start_of(s, v)
        end = float(s[-1])
        reason = end_reasons[k] if k < len(end_reasons) else ""
        completed = reason in ("", "rounds_completed")
        hit: tuple[int, float] | None = None  # (barricade index, its station with laps)
        if reason == "collision" and len(stations):
            x, y = float(trace["x"][sel[-1]]), float(trace["y"][sel[-1]])
            j = int(np.argmin(np.hypot(centers[:, 0] - x, centers[:, 1] - y)))
            lap = np.round((end - stations[j]) / L)
            hit = (j, float(stations[j] + lap * L))
        failed = not completed and reason != "collision"
        # The end of the round this attempt was driving: what it had left to meet.
        round_end = start + (np.floor((end - start) / L + 1e-9) + 1) * L
        found = []
        ahead = 0
        first_lap, last_lap = int(np.floor(start / L)), int(np.floor(end / L)) + 1
        for lap in range(first_lap, last_lap + 1):
            for j, b in enumerate(stations):
                at = float(b + lap * L)
                if at <= start:
                    continue  # behind the start: this round never met it
                is_hit = hit is not None and hit[0] == j and abs(hit[1] - at) < 1e-6
                passed = not is_hit and end >= at + PASS_MARGIN_M
                # Beside the car (its centre not yet past) or up to REACH_M ahead: met.
                reached = is_hit or passed or (failed and at - end <= REACH_M)
                if not reached:
                    # Every barricade of an unfinished round is passed, hit, met or missed.
                    ahead += int(not completed and at <= round_end)
                    continue
                if is_hit:
                    # The speed it came in at: the step before the one that stopped it.
                    speed = float(v[-2] if len(v) > 1 else v[-1])
                else:
                    speed = float(np.interp(at, s, v)) if passed else float(v[-1])
                found.append((at, {
                    "index": j,
                    "station_m": float(b),
                    "track_position_m": float(positions[j]),
                    "passed": bool(passed),
                    "hit": bool(is_hit),
                    "curvature_1pm": curvature[j],
                    "speed_kmh": speed,
                    "round": rounds_before + int(np.floor((at - start) / L)),
                    "attempt": int(k),
                }))  # fmt: skip
        rows += [row for _, row in sorted(found, key=lambda f: f[0])]
        ends.append({
            "attempt": int(k),
            "reason": reason or "rounds_completed",
            "station_m": float(np.mod(end, L)),
            "curvature_1pm": local_curvature(track, float(np.mod(end, L))),
            "speed_kmh": float(v[-2] if reason == "collision" and len(v) > 1 else v[-1]),
            "barricades_ahead": int(ahead),
        })  # fmt: skip
        rounds_before += int(np.floor((end - start) / L + 1e-9)) + (0 if completed else 1)
    return rows, ends


def counts(
    rows: list[dict[str, Any]], attempts: list[dict[str, Any]] | None = None
) -> dict[str, Any]:
    """`barricades_total` (met), `barricades_passed`, `barricades_hit` of the rows; with the
    attempts' rows also `barricades_missed` (never reached: an attempt ended before them)
    and `barricades_passed_of_road`, passed / (met + missed), None without barricades."""
    out: dict[str, Any] = {
        "barricades_total": len(rows),
        "barricades_passed": sum(bool(r["passed"]) for r in rows),
        "barricades_hit": sum(bool(r["hit"]) for r in rows),
    }
    if attempts is not None:
        missed = sum(int(a["barricades_ahead"]) for a in attempts)
        on_road = len(rows) + missed
        out["barricades_missed"] = missed
        out["barricades_passed_of_road"] = out["barricades_passed"] / on_road if on_road else None
    return out


def by_curvature(rows: list[dict[str, Any]], edges_1pm: Sequence[float]) -> list[dict[str, float]]:
    """Encounters, hits and the hit rate per curvature bin [edges[i], edges[i+1])."""
    k = np.array([r["curvature_1pm"] for r in rows], dtype=np.float64)
    hit = np.array([r["hit"] for r in rows], dtype=bool)
    out = []
    for lo, hi in itertools.pairwise(edges_1pm):
        m = (k >= lo) & (k < hi)
        n = int(m.sum())
        out.append({"lo_1pm": float(lo), "hi_1pm": float(hi), "encounters": n,
                    "hits": int(hit[m].sum()),
                    "hit_rate": float(hit[m].mean()) if n else float("nan")})  # fmt: skip
    return out
