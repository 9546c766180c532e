import pytest

from workers.human.synth import default_session


@pytest.fixture(scope="session")
def default_demos():
    """The default experiment: 4 participants, 2 practice + 8 recorded rounds each."""
    return default_session(seed=0)  # shared with the rest of the run (cached)
