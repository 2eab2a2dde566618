import pytest

from thetaplan.scenario import load_scenario


@pytest.fixture(scope="session")
def bridge():
    return load_scenario()
