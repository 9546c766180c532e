"""An automated Turing judge: the classifier two-sample test (C2ST) on windows of driving.

A scikit-learn classifier learns to tell 10 s windows of one driver from windows of a
reference driver (a held-out session of the expert), taken at the same stretches of road.
Its cross-validated accuracy measures how distinguishable the two are: 50 % means nothing
in the motion gives the driver away, 100 % that every window does.

- Windows start at fixed stations (every `stride_m` along the lap); each round contributes
  the 10 s (100 samples at 10 Hz) that begin where it first passes a start station.
- Features per channel (D, V, steering, torque; the channels both drivers have): mean,
  standard deviation, min, max, mean |Δ| and standard deviation of Δ per step, end minus
  start. Each is taken relative to a location baseline, the mean feature of a third set of
  windows (the expert's fit session) at the same start station, so the classifier compares
  drivers at the same place instead of learning the road.
- Folds keep whole rounds together (StratifiedGroupKFold), so windows of one round never
  sit on both sides of a split; the two classes are balanced by subsampling.
- The 95 % interval is Wilson's score interval for the pooled out-of-fold predictions.
  Windows of one round are correlated, so the interval is a lower bound on the uncertainty.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from workers.errors import UserError

SAMPLE_HZ = 10.0
WINDOW_S = 10.0
WINDOW_STRIDE_M = 100.0
MATCH_TOLERANCE_M = 5.0  # a round's first sample must lie this close past the start station
CHANNELS = ("D", "V", "steering", "torque")
N_FOLDS = 5
N_TREES = 100  # forest size; a few hundred windows per class need no more
Z_95 = 1.959964


@dataclass
class Trace:
    """Per-step arrays of one driver's rounds (station in the lap, channels, round ids)."""

    station_in_lap: np.ndarray
    round_ids: np.ndarray
    channels: dict[str, np.ndarray]  # "D", "V", and optionally "steering", "torque"


@dataclass
class JudgeResult:
    accuracy: float
    ci95: tuple[float, float]
    n_windows: int  # per class, after balancing
    channels: tuple[str, ...]

    def summary(self) -> dict[str, object]:
        return {
            "accuracy": self.accuracy,
            "ci95": list(self.ci95),
            "n_windows_per_class": self.n_windows,
            "channels": list(self.channels),
        }


def wilson_interval(successes: int, n: int, z: float = Z_95) -> tuple[float, float]:
    if n <= 0:
        return (float("nan"), float("nan"))
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


# The features of one channel's window, in the order `_window_features` returns them.
FEATURES = ("mean", "std", "min", "max", "mean_abs_step", "std_step", "end_minus_start")


def _window_features(x: np.ndarray) -> np.ndarray:
    d = np.diff(x)
    return np.array([x.mean(), x.std(), x.min(), x.max(), np.abs(d).mean(), d.std(), x[-1] - x[0]])


def windows(
    trace: Trace, track_length_m: float, channels: tuple[str, ...],
    stride_m: float = WINDOW_STRIDE_M, window_s: float = WINDOW_S,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """(features (n, F), start-station index (n,), round id (n,)) of every window."""
    n_win = round(window_s * SAMPLE_HZ)
    starts = np.arange(0.0, float(track_length_m), stride_m)
    s_all = np.asarray(trace.station_in_lap, dtype=np.float64)
    rr = np.asarray(trace.round_ids)
    feats, where, rounds = [], [], []
    for r in np.unique(rr):
        idx = np.flatnonzero(rr == r)
        s = s_all[idx]
        for j, s0 in enumerate(starts):
            past = np.flatnonzero((s >= s0) & (s < s0 + MATCH_TOLERANCE_M))
            if past.size == 0:
                continue
            i0 = int(past[0])
            if i0 + n_win > idx.size:
                continue
            seg = idx[i0 : i0 + n_win]
            feats.append(
                np.concatenate(
                    [_window_features(np.asarray(trace.channels[c])[seg]) for c in channels]
                )
            )
            where.append(j)
            rounds.append(r)
    if not feats:
        return np.zeros((0, len(FEATURES) * len(channels))), np.zeros(0, np.int64), np.zeros(0)
    return np.array(feats), np.array(where, dtype=np.int64), np.array(rounds)


def _relative(
    feats: np.ndarray, where: np.ndarray, base: dict[int, np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    keep = np.array([w in base for w in where], dtype=bool)
    out = feats.copy()
    for i, w in enumerate(where):
        if keep[i]:
            out[i] -= base[int(w)]
    return out[keep], keep


def c2st(
    driver: Trace,
    reference: Trace,
    baseline: Trace,
    track_length_m: float,
    seed: int = 0,
    channels: tuple[str, ...] | None = None,
    features: tuple[str, ...] | None = None,
) -> JudgeResult:
    """Cross-validated accuracy of telling `driver` from `reference` (both by windows).

    `features`: judge on these of FEATURES only (of every channel); None: all of them."""
    from sklearn.ensemble import RandomForestClassifier
    from sklearn.model_selection import StratifiedGroupKFold

    if channels is None:
        channels = tuple(
            c for c in CHANNELS
            if c in driver.channels and c in reference.channels and c in baseline.channels
        )  # fmt: skip
    unknown = sorted(set(features or ()) - set(FEATURES))
    if unknown or features == ():
        raise UserError(f"judge features {unknown or '()'}: choose from {', '.join(FEATURES)}")
    fb, wb, _ = windows(baseline, track_length_m, channels)
    base = {int(w): fb[wb == w].mean(axis=0) for w in np.unique(wb)}
    fa, wa, ra = windows(driver, track_length_m, channels)
    fr, wr, rr = windows(reference, track_length_m, channels)
    fa, ka = _relative(fa, wa, base)
    fr, kr = _relative(fr, wr, base)
    ra, rr = ra[ka], rr[kr]
    if features is not None:
        cols = [c * len(FEATURES) + FEATURES.index(f) for c in range(len(channels))
                for f in features]  # fmt: skip
        fa, fr = fa[:, cols], fr[:, cols]
    rng = np.random.default_rng(seed)
    n = min(len(fa), len(fr))
    if n < N_FOLDS * 2 or np.unique(ra).size < 2 or np.unique(rr).size < 2:
        raise UserError(
            f"too few windows for the judge ({len(fa)} and {len(fr)}, in "
            f"{np.unique(ra).size} and {np.unique(rr).size} rounds); drive more rounds"
        )
    ia = np.sort(rng.choice(len(fa), n, replace=False))
    ir = np.sort(rng.choice(len(fr), n, replace=False))
    x = np.vstack([fa[ia], fr[ir]])
    y = np.concatenate([np.ones(n, np.int64), np.zeros(n, np.int64)])
    # Round ids of the two drivers must not collide as groups.
    groups = np.concatenate([np.asarray(ra[ia], dtype=np.float64) * 2 + 1,
                             np.asarray(rr[ir], dtype=np.float64) * 2])  # fmt: skip
    folds = min(N_FOLDS, np.unique(ra).size, np.unique(rr).size)
    cv = StratifiedGroupKFold(n_splits=folds, shuffle=True, random_state=seed)
    correct = 0
    for train, test in cv.split(x, y, groups):
        # Group folds leave the training part unbalanced; unweighted, a forest that learns
        # nothing predicts the training majority, the test minority, and scores below 50 %.
        clf = RandomForestClassifier(
            n_estimators=N_TREES,
            min_samples_leaf=2,
            class_weight="balanced",
            random_state=seed,
            n_jobs=1,
        )
        clf.fit(x[train], y[train])
        correct += int(np.sum(clf.predict(x[test]) == y[test]))
    total = 2 * n
    return JudgeResult(correct / total, wilson_interval(correct, total), n, tuple(channels))
