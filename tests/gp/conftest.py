"""Shared fits: the synthetic default expert (8 rounds, 4.7 km) is fitted once per session."""

from __future__ import annotations

import pytest

from tests.gp.synthetic import PAPER_TRACK_LENGTH_M, SyntheticRounds, synthetic_rounds
from workers.gp import DriverGP


@pytest.fixture(scope="session")
def expert() -> SyntheticRounds:
    return synthetic_rounds(PAPER_TRACK_LENGTH_M, n_rounds=8, seed=0)


@pytest.fixture(scope="session")
def expert_fit(expert: SyntheticRounds) -> DriverGP:
    return DriverGP(expert.track_length_m, noise="homoscedastic").fit_arrays(
        expert.s_m, expert.D_m, expert.V_kmh, expert.round_ids
    )


@pytest.fixture(scope="session")
def expert_fit_hetero(expert: SyntheticRounds) -> DriverGP:
    return DriverGP(expert.track_length_m, noise="heteroscedastic").fit_arrays(
        expert.s_m, expert.D_m, expert.V_kmh, expert.round_ids
    )


@pytest.fixture(scope="session")
def short_track() -> SyntheticRounds:
    """A 1 km closed track: small enough for quick exact checks."""
    return synthetic_rounds(1000.0, n_rounds=6, seed=3)
