"""The synthetic expert with a limited look-ahead: how much slower (or faster) does it drive?

    python -m workers.human.bench_lookahead [--seeds 0 1 2 3 4] [--lookahead-m 300 150]

The paper's field-of-view hypothesis (Fig 11) from the expert's side: the expert planned
with the whole layout known, the agent sees 300 m. Here the expert (participant-1, whom
expert selection picks on `paper`/`paper17`) drives one full session (2 practice + 8
recorded rounds) per seed with the whole layout known and with each limited look-ahead
(`workers.human.plan`); a limited session and the full one of the same seed share every
random draw, so they differ by what the expert knows only.

Per session, over the recorded rounds: the speed profile V(s) (mean over rounds in 10 m
bins of the station in the lap), its mean over the lap (`mean_speed_kmh`), and the speed
bias `V_limited(s) - V_full(s)` averaged over the lap and its largest magnitude at one
bin (`max_gap_kmh`: a lap mean hides a local change); whether the session ended on a
barricade (`collision`) and how many rounds it completed. Over the seeds: the mean and the
Student's t 95 % interval. The last line printed is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from workers.human.drive import Drive
from workers.human.plan import MIN_LOOKAHEAD_M
from workers.human.profiles import DEFAULT_PROFILES, Profile
from workers.human.synth import record_session
from workers.sim import get_track

BIN_M = 10.0  # station bins of the speed profile
CONFIDENCE = 0.95


def speed_profile(drives: Sequence[Drive], length_m: float) -> np.ndarray:
    """Mean speed (km/h) per BIN_M bin of the station in the lap over the recorded rounds
    (NaN where no recorded sample fell)."""
    n_bins = math.ceil(length_m / BIN_M)
    total, count = np.zeros(n_bins), np.zeros(n_bins)
    for d in drives:
        if d.practice:
            continue
        b = np.minimum((np.mod(d["s_m"], length_m) / BIN_M).astype(int), n_bins - 1)
        np.add.at(total, b, d["V_kmh"])
        np.add.at(count, b, 1.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return total / count


def t_interval(values: Sequence[float]) -> dict[str, float | int | None]:
    """Mean and Student's t interval over the values (None bounds with fewer than two)."""
    xs = np.asarray([v for v in values if math.isfinite(v)], dtype=float)
    n = len(xs)
    if n == 0:
        return {"mean": float("nan"), "low": None, "high": None, "n": 0}
    mean = float(xs.mean())
    if n == 1:
        return {"mean": mean, "low": None, "high": None, "n": 1}
    from scipy import stats

    half = float(stats.t.ppf(0.5 + CONFIDENCE / 2, n - 1)) * float(xs.std(ddof=1)) / math.sqrt(n)
    return {"mean": mean, "low": mean - half, "high": mean + half, "n": n}


def session_measures(drives: Sequence[Drive], length_m: float) -> dict[str, Any]:
    recorded = [d for d in drives if not d.practice]
    ends = [d.meta["end_reason"] for d in drives if "end_reason" in d.meta]
    profile = speed_profile(recorded, length_m)
    return {
        "profile": profile,
        "mean_speed_kmh": float(np.nanmean(profile)) if np.isfinite(profile).any() else math.nan,
        "collision": "collision" in ends,
        "end_reason": ends[-1] if ends else "rounds_completed",
        "rounds_completed": sum("end_reason" not in d.meta for d in drives),
    }


def run(
    profile: Profile,
    seeds: Sequence[int],
    lookaheads_m: Sequence[float],
    track: str = "paper",
    layout: str = "paper17",
) -> dict[str, Any]:
    length = get_track(track).length_m
    load_start = os.getloadavg()
    conditions: list[float | None] = [None, *lookaheads_m]
    per_seed: dict[str, list[dict[str, Any]]] = {_key(c): [] for c in conditions}
    for seed in seeds:
        full = None
        for c in conditions:
            t0 = time.perf_counter()
            m = session_measures(record_session(profile, track, layout, seed=seed, lookahead_m=c),
                                 length)  # fmt: skip
            if c is None:
                full = m["profile"]
            assert full is not None
            both = np.isfinite(full) & np.isfinite(m["profile"])
            gap = m["profile"][both] - full[both]
            bias = float(np.mean(gap)) if both.any() else math.nan
            worst = float(np.max(np.abs(gap))) if both.any() else math.nan
            row = {k: v for k, v in m.items() if k != "profile"}
            row.update(seed=seed, speed_bias_kmh=bias, max_gap_kmh=worst,
                       wall_s=time.perf_counter() - t0)  # fmt: skip
            per_seed[_key(c)].append(row)
            print(f"seed {seed} look-ahead {_key(c)}: mean {row['mean_speed_kmh']:.2f} km/h, "
                  f"bias {bias:+.3f} km/h, max gap {worst:.2f} km/h, {row['end_reason']}, "
                  f"{row['wall_s']:.0f} s",
                  flush=True)  # fmt: skip
    summary = {}
    for c in conditions:
        rows = per_seed[_key(c)]
        summary[_key(c)] = {
            "mean_speed_kmh": t_interval([r["mean_speed_kmh"] for r in rows]),
            "speed_bias_kmh": t_interval([r["speed_bias_kmh"] for r in rows]),
            "max_gap_kmh": t_interval([r["max_gap_kmh"] for r in rows]),
            "collisions": sum(r["collision"] for r in rows),
            "sessions": len(rows),
        }
    return {
        "profile": profile.name,
        "track": track,
        "layout": layout,
        "seeds": list(seeds),
        "interval": f"Student's t {CONFIDENCE:.0%} over seeds",
        "bias": "V_limited(s) - V_full(s), same seed, recorded rounds, 10 m bins, lap mean",
        "summary": summary,
        "per_seed": per_seed,
        "load_average_1min": {"start": load_start[0], "end": os.getloadavg()[0]},
    }


def _key(lookahead_m: float | None) -> str:
    return "full" if lookahead_m is None else f"{lookahead_m:g}m"


def _fmt(iv: dict[str, Any], sign: bool = False) -> str:
    f = "{:+.2f}" if sign else "{:.2f}"
    if iv["low"] is None:
        return f.format(iv["mean"])
    return f"{f.format(iv['mean'])} [{f.format(iv['low'])}, {f.format(iv['high'])}]"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--lookahead-m", type=float, nargs="+", default=[300.0, 150.0])
    parser.add_argument("--participant", type=int, default=1, help="1-4 (default 1, the expert)")
    parser.add_argument("--track", default="paper")
    parser.add_argument("--layout", default="paper17")
    parser.add_argument("--out", type=Path, default=None, help="also write the JSON here")
    args = parser.parse_args(argv)
    if not 1 <= args.participant <= len(DEFAULT_PROFILES):
        parser.error(f"--participant must be 1-{len(DEFAULT_PROFILES)}")
    if any(not m >= MIN_LOOKAHEAD_M for m in args.lookahead_m):
        parser.error(f"--lookahead-m values must be at least {MIN_LOOKAHEAD_M:.0f} m")
    result = run(DEFAULT_PROFILES[args.participant - 1], args.seeds, args.lookahead_m,
                 args.track, args.layout)  # fmt: skip
    for key, s in result["summary"].items():
        print(f"{key:>6}: mean speed {_fmt(s['mean_speed_kmh'])} km/h, "
              f"bias {_fmt(s['speed_bias_kmh'], True)} km/h, "
              f"max gap {_fmt(s['max_gap_kmh'])} km/h, "
              f"collisions {s['collisions']}/{s['sessions']}")  # fmt: skip
    text = json.dumps(result)
    if args.out is not None:
        args.out.write_text(json.dumps(result, indent=2))
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
