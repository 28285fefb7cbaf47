"""Frozen stereo images: the same pixels while the camera moves (freeze.py)."""
import math

from excavator_perception.freeze import digest, FreezeDetector, turn_angle
import numpy as np


def rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def pose(swing):
    """A camera on the upper structure, 2 m from the swing axis, at swing angle `swing`."""
    return rot_z(swing) @ np.array([2.0, 0.0, 3.0]), rot_z(swing)


def test_same_pixels_while_the_camera_swings_are_frozen_until_the_pixels_change():
    det = FreezeDetector()
    img = np.arange(640 * 480 * 3, dtype=np.uint32).astype(np.uint8)
    d = digest(img, img[::-1].copy())
    assert det.update(0.0, d, *pose(0.0)) is None
    assert det.update(0.2, d, *pose(0.005)) is None      # 0.3 deg, 1 cm: not yet
    why = det.update(0.4, d, *pose(0.06))
    assert why is not None and 'frozen' in why and '3 pairs' in why
    assert det.update(0.6, d, *pose(0.0)) is not None    # back where it began: still frozen
    fresh = img.copy()
    fresh[0] ^= 1
    assert det.update(0.8, digest(fresh, img[::-1].copy()), *pose(0.0)) is None
    assert not det.frozen


def test_same_pixels_at_rest_are_not_judged():
    det = FreezeDetector()
    d = digest(b'abc', b'def')
    for k in range(50):
        assert det.update(0.1 * k, d, *pose(0.0)) is None


def test_a_time_base_that_goes_back_starts_again():
    det = FreezeDetector()
    d = digest(b'abc', b'def')
    det.update(5.0, d, *pose(0.0))
    assert det.update(5.2, d, *pose(0.5)) is not None
    assert det.update(0.1, d, *pose(0.5)) is None        # the simulator was reset
    assert det.update(0.3, d, *pose(0.5)) is None        # and the camera has not moved since


def test_a_lift_without_a_turn_is_motion_too():
    det = FreezeDetector()
    d = digest(b'x' * 100, b'y' * 100)
    p, r = pose(0.0)
    det.update(0.0, d, p, r)
    assert det.update(0.1, d, p + np.array([0.0, 0.0, 0.04]), r) is None
    assert det.update(0.2, d, p + np.array([0.0, 0.0, 0.06]), r) is not None


def test_digest_tells_the_sides_apart_and_turn_angle():
    assert digest(b'ab', b'cd') != digest(b'cd', b'ab')
    assert abs(turn_angle(rot_z(0.1), rot_z(0.4)) - 0.3) < 1e-12
