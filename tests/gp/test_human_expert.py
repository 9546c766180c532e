"""The real default expert of workers.human (simulated sessions: ~30 s, so marked slow)."""

from __future__ import annotations

import numpy as np
import pytest

from workers.gp import DriverGP


@pytest.mark.slow
@pytest.mark.parametrize("noise", ["homoscedastic", "heteroscedastic"])
def test_coverage_and_samples_on_the_workers_human_default_expert(noise: str) -> None:
    from workers.human.synth import default_expert_drives
    from workers.sim import get_track

    drives = default_expert_drives()
    length = get_track(drives[0].track).length_m
    fit = DriverGP(length, noise=noise).fit(drives)  # type: ignore[arg-type]
    d_paths, v_paths = fit.sample_paths(100, seed=0)
    for gp, paths in ((fit.D_, d_paths), (fit.V_, v_paths)):
        assert gp.n_rounds_ == 8
        assert gp.coverage_ >= 0.99
        lo, hi = gp.band()
        assert np.all((paths >= lo) & (paths <= hi))
