"""Procedurally generated tracks: seeded closed roads of the same straights and arcs as the
named ones, so that a generalization training can drive tracks the evaluation never uses.

A road is drawn from a seed: a start straight, then 6-10 bends (radii 90-700 m, the range of
the named tracks; at least one bend each way) with straights between some of them. Two of
those straights are left `Straight(None)` and `Track` solves their lengths to close the loop
(the end point is linear in straight lengths, see `workers.sim.track._close_loop`), so the
generator picks the pair that closes the loop with lengths in range. A draw is rejected and
redrawn from a seed derived from (seed, attempt) unless the road closes, measures 2.5-5 km,
and never comes back within MIN_CLEARANCE_M of itself (no self-intersection, no two road
parts side by side). The start straight is at least START_STRAIGHT_MIN_M long, so the first
barricade of every layout (`paper17`'s first station scaled to the track length, the
generators' START_CLEAR_M) stands on it; the lap seam joins the last bend to it.

The named procedural tracks are `proc-0` ... `proc-9`, track `proc-k` drawn from seed k.
Seeds 0-7 (`TRAIN_TRACKS`) are meant for training pools (`track_pool`); `proc-8` and
`proc-9` (`HELD_OUT_TRACKS`) are held out for evaluation, like `gen314`, so that an agent
can be scored on tracks it has never driven.
"""

from __future__ import annotations

import numpy as np

from workers.sim.track import Arc, Piece, Straight, Track

PROCEDURAL_PREFIX = "proc-"
TRAIN_SEEDS: tuple[int, ...] = tuple(range(8))
HELD_OUT_SEEDS: tuple[int, ...] = (8, 9)
TRAIN_TRACKS: tuple[str, ...] = tuple(f"{PROCEDURAL_PREFIX}{k}" for k in TRAIN_SEEDS)
HELD_OUT_TRACKS: tuple[str, ...] = tuple(f"{PROCEDURAL_PREFIX}{k}" for k in HELD_OUT_SEEDS)
PROCEDURAL_TRACKS: tuple[str, ...] = TRAIN_TRACKS + HELD_OUT_TRACKS

MIN_LENGTH_M = 2500.0
MAX_LENGTH_M = 5000.0
# The sharpest named bend (gen314) is 90 m, which the car takes at about 95 km/h at its
# understeer limit (~8 m/s², workers.sim.car); the widest (paper) is 700 m.
MIN_RADIUS_M = 90.0
MAX_RADIUS_M = 700.0
MIN_BEND_DEG = 20.0  # a gentler bend reads as a kink of the road
MAX_BEND_DEG = 150.0  # one arc; a longer turn is two arcs in a row
MIN_BENDS, MAX_BENDS = 6, 10
MAX_COUNTER_BENDS = 3  # bends against the loop's turning direction (at least one)
COUNTER_BEND_DEG = (MIN_BEND_DEG, 70.0)  # drawn range of those
ALONG_BEND_DEG = (30.0, 120.0)  # drawn range of the others, before they are scaled to close
# The first barricade stands at START_CLEAR_M = 200 m (generators) or at paper17's 300 m
# scaled to the track length (at most 300 · 5000 / 4700 ≈ 320 m): the start straight holds
# both (tests/sim/test_procedural.py checks it for every layout).
START_STRAIGHT_MIN_M = 350.0
START_STRAIGHT_MAX_M = 600.0
MIN_STRAIGHT_M = 40.0  # a straight between bends, when there is one
MAX_STRAIGHT_M = 400.0
CLOSING_STRAIGHT_MAX_M = 900.0  # the two solved straights
P_NO_STRAIGHT = 0.35  # chance that two bends follow each other directly (a compound curve)
# Two road parts farther apart than NEIGHBOUR_M along the road stay MIN_CLEARANCE_M apart
# (centerline to centerline: 48 m of grass between the 12 m roads). A bend of radius
# >= 90 m keeps its own points >= 60 m apart beyond 100 m of road, so only a road that
# comes back near itself fails.
MIN_CLEARANCE_M = 60.0
NEIGHBOUR_M = 100.0
CHECK_STEP_M = 5.0  # centerline sampling of the clearance check
MAX_ATTEMPTS = 5000


def is_procedural(name: str) -> bool:
    return name in PROCEDURAL_TRACKS


def procedural_seed(name: str) -> int:
    """The seed of a procedural track name (`proc-3` → 3)."""
    if not is_procedural(name):
        raise ValueError(f"{name!r} is not a procedural track; they are {PROCEDURAL_TRACKS}")
    return int(name.removeprefix(PROCEDURAL_PREFIX))


def _draw(rng: np.random.Generator) -> list[Piece] | None:
    """One candidate road (two straights left free), or None when no pair of straights
    closes it with lengths in range."""
    n_bends = int(rng.integers(MIN_BENDS, MAX_BENDS + 1))
    n_counter = int(rng.integers(1, MAX_COUNTER_BENDS + 1))
    against = np.zeros(n_bends, dtype=bool)
    # Not the first bend: the loop starts by turning its own way, away from the seam.
    against[1 + rng.choice(n_bends - 1, size=n_counter, replace=False)] = True
    raw_deg = np.where(against, rng.uniform(*COUNTER_BEND_DEG, n_bends),
                       rng.uniform(*ALONG_BEND_DEG, n_bends))  # fmt: skip
    # Bends along the loop's direction share the 360° plus what the others turned back.
    along_total = 360.0 + raw_deg[against].sum()
    raw_deg[~against] *= along_total / raw_deg[~against].sum()
    if raw_deg.max() > MAX_BEND_DEG or raw_deg.min() < MIN_BEND_DEG:
        return None
    turn_sign = 1.0 if rng.random() < 0.5 else -1.0  # counter-clockwise or clockwise loop
    angles = turn_sign * np.where(against, -raw_deg, raw_deg)
    # Log-uniform radii: as many bends of 90-250 m as of 250-700 m.
    radii = np.exp(rng.uniform(np.log(MIN_RADIUS_M), np.log(MAX_RADIUS_M), n_bends))

    pieces: list[Piece] = [Straight(float(rng.uniform(START_STRAIGHT_MIN_M,
                                                      START_STRAIGHT_MAX_M)))]  # fmt: skip
    candidates: list[int] = []  # indices of straights that may be left free
    for b in range(n_bends):
        pieces.append(Arc(float(radii[b]), float(angles[b])))
        if b == n_bends - 1:
            break  # the last bend ends heading east, into the start straight
        # Every gap can hold a closing straight; a kept gap has its own drawn straight.
        length = (
            0.0 if rng.random() < P_NO_STRAIGHT else rng.uniform(MIN_STRAIGHT_M, MAX_STRAIGHT_M)
        )
        candidates.append(len(pieces))
        pieces.append(Straight(float(length)))
    return _choose_closing_pair(pieces, candidates, rng)


def _choose_closing_pair(
    pieces: list[Piece], candidates: list[int], rng: np.random.Generator
) -> list[Piece] | None:
    """Free two straights whose solved lengths close the loop within range; a random one
    of the pairs that do. A straight drawn 0 m long is dropped when not chosen."""
    headings, (dx, dy) = _headings_and_end(pieces)
    options = []
    for a in range(len(candidates)):
        for b in range(a + 1, len(candidates)):
            i, j = candidates[a], candidates[b]
            cxi, syi = np.cos(headings[i]), np.sin(headings[i])
            cxj, syj = np.cos(headings[j]), np.sin(headings[j])
            det = cxi * syj - cxj * syi  # sine of the angle between the two straights
            if abs(det) < 0.5:  # nearer parallel than 30°: the lengths blow up
                continue
            # Cramer's rule for disp + ei·ui + ej·uj = 0 (ei, ej: lengths added).
            ei = (-dx * syj + dy * cxj) / det
            ej = (-cxi * dy + syi * dx) / det
            new = (_length(pieces[i]) + ei, _length(pieces[j]) + ej)
            if all(MIN_STRAIGHT_M <= x <= CLOSING_STRAIGHT_MAX_M for x in new):
                options.append((i, j))
    if not options:
        return None
    i, j = options[int(rng.integers(len(options)))]
    out: list[Piece] = []
    for k, p in enumerate(pieces):
        if k in (i, j):
            out.append(Straight(None))
        elif isinstance(p, Straight) and _length(p) == 0.0:
            continue
        else:
            out.append(p)
    return out


def _length(p: Piece) -> float:
    assert isinstance(p, Straight) and p.length_m is not None
    return p.length_m


def _headings_and_end(pieces: list[Piece]) -> tuple[list[float], tuple[float, float]]:
    """Start heading (rad) of every piece and the end point of the chain from the origin."""
    h, x, y = 0.0, 0.0, 0.0
    headings = []
    for p in pieces:
        headings.append(h)
        if isinstance(p, Straight):
            x += _length(p) * np.cos(h)
            y += _length(p) * np.sin(h)
        else:
            turn = np.deg2rad(p.angle_deg)
            sign = np.sign(turn)
            # The chord of an arc: its center is R along the normal to the inside.
            x += sign * p.radius_m * (np.sin(h + turn) - np.sin(h))
            y += sign * p.radius_m * (np.cos(h) - np.cos(h + turn))
            h += turn
    return headings, (float(x), float(y))


def min_clearance_m(track: Track, step_m: float = CHECK_STEP_M) -> float:
    """The least centerline distance between two points more than NEIGHBOUR_M apart
    along the road (the lap wraps), up to MIN_CLEARANCE_M (the check needs no more; inf
    when no such pair is that close): small where the road comes back near itself."""
    from scipy.spatial import cKDTree

    pts = track.sample(step_m)[:, :2]
    s = np.arange(len(pts)) * step_m
    # Only pairs closer than the clearance matter: a k-d tree finds them without the
    # N² distance matrix (0.5 s per track on a loaded machine).
    pairs = cKDTree(pts).query_pairs(MIN_CLEARANCE_M, output_type="ndarray")
    if len(pairs) == 0:
        return float("inf")
    ds = np.abs(s[pairs[:, 0]] - s[pairs[:, 1]])
    far = np.minimum(ds, track.length_m - ds) > NEIGHBOUR_M
    if not far.any():
        return float("inf")
    gap = pts[pairs[far, 0]] - pts[pairs[far, 1]]
    return float(np.hypot(gap[:, 0], gap[:, 1]).min())


def _acceptable(track: Track) -> bool:
    return (
        MIN_LENGTH_M <= track.length_m <= MAX_LENGTH_M and min_clearance_m(track) >= MIN_CLEARANCE_M
    )


def generate(seed: int, name: str | None = None) -> Track:
    """The procedural track of `seed` (the same road for the same seed, on any machine:
    numpy's PCG64 from the SeedSequence of (seed, attempt))."""
    name = name or f"{PROCEDURAL_PREFIX}{seed}"
    for attempt in range(MAX_ATTEMPTS):
        rng = np.random.default_rng([seed, attempt])
        pieces = _draw(rng)
        if pieces is None:
            continue
        try:
            track = Track(name, pieces)
        except ValueError:
            continue  # the solver disagreed with the pre-check (rounding): redraw
        if _acceptable(track):
            track.description = _describe(track, seed, attempt)
            return track
    raise RuntimeError(f"no acceptable procedural track for seed {seed} in {MAX_ATTEMPTS} draws")


def _describe(track: Track, seed: int, attempt: int) -> str:
    radii = [r for r, _ in track.radii()]
    turn = sum(a for _, a in track.radii())
    against = sum((a > 0) != (turn > 0) for _, a in track.radii())
    use = "held out for evaluation" if seed in HELD_OUT_SEEDS else "for training"
    return (
        f"Procedural road (seed {seed}, draw {attempt}), {use}: {track.length_m / 1000:.2f} km, "
        f"{len(radii)} bends of radius {min(radii):.0f}-{max(radii):.0f} m, "
        f"{against} against the loop's turn."
    )
