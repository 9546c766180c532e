"""DriverGP from workers.human drives: practice rounds left out, one driver at a time."""

from __future__ import annotations

import numpy as np
import pytest

from tests.gp.helpers import rounds_to_drives
from tests.gp.synthetic import SyntheticRounds
from workers.gp import DriverGP


def test_fit_from_drives_excludes_practice(short_track: SyntheticRounds) -> None:
    drives = rounds_to_drives(short_track, practice_rounds=2)
    fit = DriverGP(short_track.track_length_m).fit(drives)
    used = [d for d in drives if not d.practice]
    assert fit.rounds_ == [d.round for d in used]
    assert fit.D_.n_rounds_ == len(used) == 4
    assert fit.D_.n_points_ == sum(len(d) for d in used)
    assert fit.driver_ == "synthetic-expert"
    # Same as fitting the arrays of the recorded rounds directly.
    keep = short_track.round_ids > 2
    direct = DriverGP(short_track.track_length_m).fit_arrays(
        short_track.s_m[keep],
        short_track.D_m[keep],
        short_track.V_kmh[keep],
        short_track.round_ids[keep],
    )
    np.testing.assert_allclose(fit.V_.mean_, direct.V_.mean_)
    assert fit.summary()["D"]["coverage"] >= 0.99


def test_several_drivers_or_only_practice_are_refused(short_track: SyntheticRounds) -> None:
    a = rounds_to_drives(short_track, driver="a")
    b = rounds_to_drives(short_track, driver="b")
    with pytest.raises(ValueError, match="one driver at a time"):
        DriverGP(short_track.track_length_m).fit(a + b)
    practice = rounds_to_drives(short_track, practice_rounds=10)
    with pytest.raises(ValueError, match="no non-practice drives"):
        DriverGP(short_track.track_length_m).fit(practice)
    one = rounds_to_drives(short_track)[:1]
    with pytest.raises(ValueError, match="at least 2"):
        DriverGP(short_track.track_length_m).fit(one)
