"""The state publisher's core against the kinematics core's FK (plain pytest, no ROS)."""
import math

from excavator_description.kinematics import ExcavatorKinematics, JOINT_NAMES
from excavator_description.urdf import load_model, mjcf_to_urdf, quat_to_matrix
from excavator_state_publisher.core import (axis_angle_quat, compose, quat_mul, RateGate,
                                            RobotTree, rpy_to_quat, to_matrix, Transform)
import numpy as np
import pinocchio as pin
import pytest

LINKS = ('turret', 'boom', 'stick', 'bucket')
TOL = 1e-9  # [m], [rad]: the core is exact; the bound is 1 mm


@pytest.fixture(scope='module')
def kin():
    return ExcavatorKinematics()


@pytest.fixture(scope='module')
def tree():
    return RobotTree.from_urdf(mjcf_to_urdf())


def configs(kin, n=250, seed=1):
    rng = np.random.default_rng(seed)
    cols = [rng.uniform(-math.pi, math.pi, n)]
    cols += [rng.uniform(kin.lower[i], kin.upper[i], n) for i in (1, 2, 3)]
    return np.column_stack(cols)


def rot_err(a, b) -> float:
    return float(np.linalg.norm(pin.log3(a.T @ b)))


def test_the_tree_is_the_graphs_chain(tree):
    assert tree.root == 'base_link'
    assert set(tree.moving_joints) == set(JOINT_NAMES)
    assert [j.name for j in tree.chain('bucket')] == list(JOINT_NAMES)
    assert {t.child for t in tree.static()} == {'laser_upper', 'laser_lower', 'laser_low',
                                                'bucket_tip', 'stereo_left_optical',
                                                'stereo_right_optical',
                                                'boom_stereo_left_optical',
                                                'boom_stereo_right_optical'}


def test_transforms_from_joint_angles_equal_the_kinematics_fk(kin, tree):
    """The chain base_link -> turret -> boom -> stick -> bucket composed from moving()'s
    transforms: every link frame equals pinocchio's MJCF FK, the bucket pivot kin.fk()."""
    data = kin.model.createData()
    worst_pos = worst_rot = 0.0
    for q in configs(kin):
        moving, missing = tree.moving(list(JOINT_NAMES), q.tolist())
        assert not missing
        parents = ('base_link',) + LINKS[:-1]
        assert [(t.parent, t.child) for t in moving] == list(zip(parents, LINKS))
        pin.framesForwardKinematics(kin.model, data, q)
        pose = moving[0]
        for i, link in enumerate(LINKS):
            if i:
                pose = compose(pose, moving[i])
            ref = data.oMf[kin.model.getFrameId(link, pin.FrameType.BODY)]
            m = to_matrix(pose)
            worst_pos = max(worst_pos, np.linalg.norm(m[:3, 3] - ref.translation))
            worst_rot = max(worst_rot, rot_err(m[:3, :3], ref.rotation))
        task = kin.fk(q)
        worst_pos = max(worst_pos, np.linalg.norm(np.array(pose.translation) - task[:3]))
        # The bucket's pitch q = boom + stick + bucket, about the turret's y.
        expect = pin.exp3(np.array([0.0, 0.0, q[0]])) @ pin.exp3(np.array([0.0, task[3], 0.0]))
        worst_rot = max(worst_rot, rot_err(to_matrix(pose)[:3, :3], expect))
    assert worst_pos < TOL and worst_rot < TOL


def test_pose_of_follows_the_chain(kin, tree):
    q = configs(kin, 1)[0]
    pose = tree.pose('bucket_tip', dict(zip(JOINT_NAMES, q)))
    data = kin.model.createData()
    pin.framesForwardKinematics(kin.model, data, q)
    bucket = data.oMf[kin.model.getFrameId('bucket', pin.FrameType.BODY)]
    np.testing.assert_allclose(pose.translation, bucket.act(np.array([1.5, 0.0, 0.0])),
                               atol=TOL)
    assert tree.pose('base_link', {}).translation == (0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match='not in the tree'):
        tree.chain('truck')


def test_static_frames_are_the_mjcf_mounts(tree):
    model = load_model()
    static = {t.child: t for t in tree.static()}
    for name in ('laser_upper', 'laser_lower', 'laser_low'):
        site = model.site(name)
        assert static[name].parent == 'turret'
        np.testing.assert_allclose(static[name].translation, site.pos, atol=TOL)
        np.testing.assert_allclose(to_matrix(static[name])[:3, :3], quat_to_matrix(site.quat),
                                   atol=TOL)
    for side in ('left', 'right'):
        cam = model.camera(f'stereo_{side}')
        t = static[f'stereo_{side}_optical']
        np.testing.assert_allclose(t.translation, cam.pos, atol=TOL)
        rot = to_matrix(t)[:3, :3]
        # Optical: z forward (the camera looks along its -z in MuJoCo), y down.
        mj = quat_to_matrix(cam.quat)
        np.testing.assert_allclose(rot[:, 2], -mj[:, 2], atol=TOL)
        np.testing.assert_allclose(rot[:, 1], -mj[:, 1], atol=TOL)
        assert rot[2, 2] < 0.0 and rot[0, 2] > 0.9  # forward and 12 deg down


def test_moving_ignores_other_names_and_reports_missing_ones(tree):
    moving, missing = tree.moving(['track', 'boom_joint'], [1.0, 0.2])
    assert [t.child for t in moving] == ['boom']
    assert missing == ['swing_joint', 'stick_joint', 'bucket_joint']
    with pytest.raises(ValueError, match='nan'):
        tree.moving(['boom_joint'], [float('nan')])
    with pytest.raises(ValueError, match='2 joint names but 1'):
        tree.moving(['boom_joint', 'stick_joint'], [0.1])


PRISMATIC = '''<robot name="r"><link name="a"/><link name="b"/>
<joint name="slide" type="prismatic"><parent link="a"/><child link="b"/>
<origin xyz="1 0 0" rpy="0 0 1.5707963267948966"/><axis xyz="1 0 0"/>
<limit lower="0" upper="1" effort="1" velocity="1"/></joint></robot>'''


def test_prismatic_joints_slide_along_their_axis_in_the_child_frame():
    t = RobotTree.from_urdf(PRISMATIC).moving(['slide'], [0.5])[0][0]
    np.testing.assert_allclose(t.translation, (1.0, 0.5, 0.0), atol=1e-12)


@pytest.mark.parametrize('xml, why', [
    ('<robot', 'not XML'),
    ('<model/>', 'not a <robot>'),
    ('<robot><link name="a"/><link name="b"/></robot>', '2 root links'),
    ('<robot><link name="a"/><link name="b"/><joint name="f" type="floating"><parent link="a"/>'
     '<child link="b"/></joint></robot>', 'floating'),
    ('<robot><link name="a"/><link name="b"/><joint name="j" type="revolute"><parent link="a"/>'
     '<child link="b"/><axis xyz="0 0 0"/></joint></robot>', 'zero axis'),
    ('<robot><link name="a"/><link name="b"/><joint name="j" type="fixed"><parent link="a"/>'
     '<child link="b"/><origin xyz="1 nan 0"/></joint></robot>', 'finite'),
])
def test_descriptions_it_cannot_use_are_refused_with_a_reason(xml, why):
    with pytest.raises(ValueError, match=why):
        RobotTree.from_urdf(xml)


def test_quaternions_agree_with_pinocchio():
    rng = np.random.default_rng(4)
    for _ in range(100):
        r, p, y = rng.uniform(-math.pi, math.pi, 3)
        m = to_matrix(Transform('a', 'b', (0, 0, 0), rpy_to_quat(r, p, y)))[:3, :3]
        assert rot_err(m, pin.rpy.rpyToMatrix(r, p, y)) < 1e-12
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = rng.uniform(-3.0, 3.0)
        qa = axis_angle_quat(axis, angle)
        m = to_matrix(Transform('a', 'b', (0, 0, 0), qa))[:3, :3]
        assert rot_err(m, pin.exp3(axis * angle)) < 1e-12
        qb = rpy_to_quat(r, p, y)
        m = to_matrix(Transform('a', 'b', (0, 0, 0), quat_mul(qa, qb)))[:3, :3]
        assert rot_err(m, pin.exp3(axis * angle) @ pin.rpy.rpyToMatrix(r, p, y)) < 1e-12
    with pytest.raises(ValueError, match='cannot compose'):
        compose(Transform('a', 'b', (0, 0, 0), (0, 0, 0, 1)),
                Transform('c', 'd', (0, 0, 0), (0, 0, 0, 1)))


def test_rate_gate():
    every = RateGate(0.0)
    assert all(every.due(t) for t in (0.0, 0.0, 0.01))
    gate = RateGate(50.0)
    opened = [t for t in np.arange(0.0, 1.0, 0.01) if gate.due(float(t))]
    assert len(opened) == 50
    assert gate.due(0.0)  # time went back: a reset
