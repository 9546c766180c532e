import pytest

from workers.human.synth import synthesize


@pytest.fixture(scope="session")
def default_demos():
    """The default experiment: 4 participants, 2 practice + 8 recorded rounds each."""
    return synthesize(seed=0)
