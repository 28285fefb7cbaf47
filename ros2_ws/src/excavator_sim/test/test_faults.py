"""The injected sensor faults (faults.py): what each one publishes, and the refusals."""
import math

from excavator_sim import faults
import numpy as np
import pytest


def test_laser_faults_replace_or_drop_the_ranges():
    true = np.array([3.0, 4.5, math.inf], dtype=np.float32)
    assert faults.laser_ranges('none', true) is true
    assert faults.laser_ranges('stop', true) is None
    nan = faults.laser_ranges('nan', true)
    assert nan.dtype == np.float32 and nan.shape == true.shape and np.isnan(nan).all()
    assert np.isposinf(faults.laser_ranges('inf', true)).all()
    with pytest.raises(ValueError, match='unknown laser fault'):
        faults.laser_ranges('smoke', true)


def test_the_checks_refuse_other_values_with_the_choices():
    check = faults.check(faults.LASER_FAULTS)
    assert check('nan') is None
    assert check('NaN') == "must be one of none, stop, nan, inf; got 'NaN'"
    assert faults.check(faults.STEREO_FAULTS)('stop') is not None


def test_a_frozen_stereo_pair_repeats_the_last_good_one():
    freeze = faults.StereoFreeze()
    a, b, c = (np.full((2, 2, 3), v, np.uint8) for v in (1, 2, 3))
    assert freeze.pair(a, a)[0] is a
    freeze.set('freeze')
    assert freeze.pair(b, b)[0] is a and freeze.pair(c, c)[1] is a
    freeze.set('none')
    assert freeze.pair(c, c)[0] is c
    with pytest.raises(ValueError):
        freeze.set('blur')
