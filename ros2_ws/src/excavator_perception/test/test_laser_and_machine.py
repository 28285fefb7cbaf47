"""Scans to beams and points; mounts, self filter and joint history from the model."""
import math

from excavator_perception.laser import check_ranges, check_scan, scan_beams
from excavator_perception.machine import JointHistory, joints_from_state
import numpy as np
import pytest

A0, A1, INC = math.radians(-135.0), math.radians(135.0), math.radians(0.25)


def test_a_good_layout_passes_and_bad_ones_say_why():
    assert check_scan(1081, A0, A1, INC, 0.1, 30.0) is None
    assert 'no ranges' in check_scan(0, A0, A1, INC, 0.1, 30.0)
    assert 'make 1081 beams' in check_scan(500, A0, A1, INC, 0.1, 30.0)
    assert 'angle_increment is 0' in check_scan(1081, A0, A1, 0.0, 0.1, 30.0)
    assert 'non-finite' in check_scan(1081, math.nan, A1, INC, 0.1, 30.0)
    assert 'range_min' in check_scan(1081, A0, A1, INC, 5.0, 1.0)


def test_ranges_without_information_say_why():
    assert check_ranges(np.array([1.0, np.inf, np.nan])) is None
    assert 'NaN' in check_ranges(np.full(10, np.nan))
    assert 'none of the 10 ranges is finite' in check_ranges(np.full(10, np.inf))
    assert 'no ranges' in check_ranges(np.zeros(0))


def test_beams_follow_the_site_pose_and_rep117():
    rot = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # turned 90 deg
    origin = np.array([1.0, 2.0, 2.4])
    ranges = [5.0, np.inf, np.nan, -np.inf, 0.05, 40.0]
    b = scan_beams(ranges, 0.0, math.pi / 2, 0.1, 30.0, origin, rot)
    # Kept: the echo, +inf and 40 m (beyond range_max: no echo); dropped: NaN, -inf, 0.05 m.
    assert len(b.ranges) == 3
    assert b.echo.tolist() == [True, False, False]
    assert np.isinf(b.ranges[1:]).all()
    np.testing.assert_allclose(b.points, [[1.0, 7.0, 2.4]], atol=1e-12)  # beam 0 along site x
    np.testing.assert_allclose(b.dirs[1], [-1.0, 0.0, 0.0], atol=1e-12)  # beam 1 at +90 deg
    assert b.height == pytest.approx(2.4)


def test_mounts_come_from_the_model(machine):
    machine.set_joints([0.0, -0.6, 1.5, 2.2])
    pos, rot = machine.site_pose('laser_upper')
    np.testing.assert_allclose(pos, [1.45, 1.25, 2.4], atol=1e-9)
    np.testing.assert_allclose(rot, np.eye(3), atol=1e-9)
    assert machine.site_pose('laser_lower')[0][2] == pytest.approx(1.9)
    machine.set_joints([math.pi / 2, -0.6, 1.5, 2.2])
    pos, rot = machine.site_pose('laser_upper')
    np.testing.assert_allclose(pos, [-1.25, 1.45, 2.4], atol=1e-9)
    np.testing.assert_allclose(rot[:, 0], [0.0, 1.0, 0.0], atol=1e-9)  # beam 0 turns along
    machine.set_joints([0.0, -0.6, 1.5, 2.2])
    pl, rl = machine.optical_pose('stereo_left')
    pr, _ = machine.optical_pose('stereo_right')
    assert np.linalg.norm(pl - pr) == pytest.approx(0.5)
    # Optical z (forward) is the turret's x pitched 12 deg down; optical x (right) is -y.
    np.testing.assert_allclose(rl[:, 2], [math.cos(math.radians(12)), 0.0,
                                          -math.sin(math.radians(12))], atol=1e-4)
    np.testing.assert_allclose(rl[:, 0], [0.0, -1.0, 0.0], atol=1e-6)
    with pytest.raises(KeyError, match='no site'):
        machine.site_pose('laser_missing')


def test_self_mask_finds_the_arm_and_the_payload_only(machine):
    machine.set_joints([0.0, -0.6, 1.5, 2.2])
    pivot = machine.data.xpos[machine.bucket_id].copy()
    stick = next(g for g in machine.geoms() if g.name == 'stick')
    pts = np.array([stick.pos, pivot + [0.0, 0.0, 0.05], [1.0, 6.0, 2.0], [7.0, 0.0, 0.1]])
    assert machine.self_mask(pts).tolist() == [True, True, False, False]
    machine.set_joints([math.pi / 2, -0.6, 1.5, 2.2])  # the arm swings away
    assert not machine.self_mask(pts[:1])[0]


def test_joint_history_interpolates_and_refuses_far_stamps():
    h = JointHistory(max_extrapolation=0.05)
    assert h.at(1.0) is None
    h.add(1.0, np.zeros(4))
    h.add(1.1, np.ones(4))
    np.testing.assert_allclose(h.at(1.025), np.full(4, 0.25))
    np.testing.assert_allclose(h.at(1.14), np.ones(4))
    assert h.at(1.2) is None
    h.add(0.5, np.full(4, 2.0))  # time jumped back: history restarts
    np.testing.assert_allclose(h.at(0.5), np.full(4, 2.0))
    assert h.at(1.0) is None


def test_joints_are_picked_by_name():
    names = ['stick_joint', 'swing_joint', 'bucket_joint', 'boom_joint', 'extra']
    np.testing.assert_allclose(joints_from_state(names, [3.0, 1.0, 4.0, 2.0, 9.0]),
                               [1.0, 2.0, 3.0, 4.0])
    assert joints_from_state(names[:3], [1.0, 2.0, 3.0]) is None
