"""Fixtures shared by the tests of every package (pytest.ini is at this root)."""
from excavator_description.kinematics import ExcavatorKinematics
import pytest


@pytest.fixture(scope='module')
def kin() -> ExcavatorKinematics:
    """The kinematics of the one model (MJCF), one per test module, as the copies were."""
    return ExcavatorKinematics()
