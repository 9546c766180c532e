"""The named tracks. Add a track by adding one entry to `_TRACK_PIECES`.

Besides the hand-drawn `paper` and `gen314`, `proc-0` ... `proc-9` are procedurally
generated from their seeds (`workers.sim.procedural`: proc-0..7 for training pools,
proc-8..9 held out for evaluation); they are drawn when first asked for, not at import.
"""

from __future__ import annotations

from functools import cache

from workers.errors import UserError
from workers.sim.procedural import PROCEDURAL_TRACKS, generate, procedural_seed
from workers.sim.track import Arc, Piece, Straight, Track

_TRACK_PIECES: dict[str, tuple[str, list[Piece]]] = {
    # About 4.7 km of straights and curves (radii 180-700 m, bends both ways), like the
    # paper's Unity road. The start line sits at the west end of a long straight.
    "paper": (
        "The paper's road: about 4.7 km, curve radii 180-700 m, bends both ways.",
        [
            Straight(None),
            Arc(300, 60),
            Straight(300),
            Arc(200, 34),
            Arc(700, -20),
            Arc(350, 100),
            Straight(600),
            Arc(500, 90),
            Straight(None),
            Arc(350, 40),
            Arc(200, -36),
            Arc(180, 92),
        ],
    ),
    # The generalization road: about 3.14 km, curvier, four bends of 120 m radius or less.
    "gen314": (
        "Generalization road: about 3.14 km, curvier, sharp bends down to 90 m radius.",
        [
            Straight(None),
            Arc(120, 90),
            Straight(300),
            Arc(150, 72),
            Arc(110, -66),
            Arc(300, 77),
            Straight(200),
            Arc(200, 90),
            Straight(None),
            Arc(90, 60),
            Arc(250, -44),
            Arc(100, 81),
        ],
    ),
}

TRACKS: tuple[str, ...] = (*_TRACK_PIECES, *PROCEDURAL_TRACKS)


@cache
def get_track(name: str) -> Track:
    """The named track; an unknown name raises ValueError listing the valid ones."""
    if name in PROCEDURAL_TRACKS:
        return generate(procedural_seed(name), name)
    if name not in _TRACK_PIECES:
        raise UserError(f"unknown track {name!r}; choose one of: {', '.join(TRACKS)}")
    description, pieces = _TRACK_PIECES[name]
    return Track(name, pieces, description)
