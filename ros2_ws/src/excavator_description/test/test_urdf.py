"""The generated URDF against the MJCF it comes from (no ROS).

pinocchio's URDF parser reads the URDF; its forward kinematics is compared with pinocchio's MJCF
parse (the kinematics core's model) and with MuJoCo's own, at random joint angles within the
limits: every link frame, the bucket pivot, the sensor frames and the visuals.
"""
import math
import xml.etree.ElementTree as ET

from excavator_description import urdf as urdf_mod
from excavator_description.kinematics import ExcavatorKinematics, JOINT_NAMES
from excavator_description.urdf import base_pose, matrix_to_rpy, mjcf_to_urdf, quat_to_matrix
import mujoco
import numpy as np
import pinocchio as pin
import pytest

N_CONFIGS = 250
LINKS = ('base_link', 'turret', 'boom', 'stick', 'bucket')
SENSOR_FRAMES = ('laser_upper', 'laser_lower', 'laser_low',
                 'stereo_left_optical', 'stereo_right_optical',
                 'boom_stereo_left_optical', 'boom_stereo_right_optical')
POS_TOL = 1e-3    # [m] the bound
ROT_TOL = 1e-6    # [rad]
OPTICAL = np.diag([1.0, -1.0, -1.0])


@pytest.fixture(scope='module')
def kin():
    return ExcavatorKinematics()


@pytest.fixture(scope='module')
def text():
    return mjcf_to_urdf()


@pytest.fixture(scope='module')
def urdf_model(text):
    return pin.buildModelFromXML(text)


@pytest.fixture(scope='module')
def mj():
    model = urdf_mod.load_model()
    return model, mujoco.MjData(model)


def configs(kin, n=N_CONFIGS, seed=15):
    """n joint configurations [rad] uniform within the limits (swing in [-pi, pi])."""
    rng = np.random.default_rng(seed)
    cols = [rng.uniform(-math.pi, math.pi, n)]
    cols += [rng.uniform(kin.lower[i], kin.upper[i], n) for i in (1, 2, 3)]
    return np.column_stack(cols)


def urdf_q(model, q):
    """pinocchio's configuration of the URDF model: a continuous joint is (cos, sin)."""
    out = pin.neutral(model)
    for name, value in zip(JOINT_NAMES, q):
        joint = model.joints[model.getJointId(name)]
        if joint.nq == 2:
            out[joint.idx_q:joint.idx_q + 2] = (math.cos(value), math.sin(value))
        else:
            out[joint.idx_q] = value
    return out


def rot_err(a, b) -> float:
    return float(np.linalg.norm(pin.log3(np.asarray(a).T @ np.asarray(b))))


def mujoco_fk(mj, q):
    model, data = mj
    for name, value in zip(JOINT_NAMES, q):
        data.qpos[model.joint(name).qposadr[0]] = value
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)
    return data


def test_parses_as_xml_with_the_graphs_names(text):
    root = ET.fromstring(text)
    assert root.tag == 'robot' and root.get('name') == 'excavator'
    links = [e.get('name') for e in root.findall('link')]
    assert len(links) == len(set(links))
    assert set(LINKS + SENSOR_FRAMES + ('bucket_tip',)) == set(links)
    joints = {e.get('name'): e for e in root.findall('joint')}
    assert set(JOINT_NAMES) <= set(joints)
    assert joints['swing_joint'].get('type') == 'continuous'
    for name in JOINT_NAMES[1:]:
        assert joints[name].get('type') == 'revolute'
    # A tree rooted at base_link: every other link is the child of exactly one joint.
    children = [j.find('child').get('link') for j in joints.values()]
    assert sorted(children) == sorted(set(links) - {'base_link'})
    assert {j.find('parent').get('link') for j in joints.values()} <= set(links)
    chain = [(joints[n].find('parent').get('link'), joints[n].find('child').get('link'))
             for n in JOINT_NAMES]
    assert chain == list(zip(LINKS[:-1], LINKS[1:]))


def test_limits_and_inertias_are_the_mjcfs(kin, urdf_model):
    for i, name in enumerate(JOINT_NAMES):
        jid = urdf_model.getJointId(name)
        j = urdf_model.joints[jid]
        assert urdf_model.velocityLimit[j.idx_v] == pytest.approx(kin.velocity_limit[i])
        assert urdf_model.effortLimit[j.idx_v] == pytest.approx(kin.effort_limit[i])
        if i > 0:
            assert urdf_model.lowerPositionLimit[j.idx_q] == pytest.approx(kin.lower[i])
            assert urdf_model.upperPositionLimit[j.idx_q] == pytest.approx(kin.upper[i])
        assert urdf_model.damping[j.idx_v] == pytest.approx(kin.model.damping[i])
        mine, theirs = urdf_model.inertias[jid], kin.model.inertias[kin.model.getJointId(name)]
        assert mine.mass == pytest.approx(theirs.mass)
        np.testing.assert_allclose(mine.lever, theirs.lever, atol=1e-12)
        np.testing.assert_allclose(mine.inertia, theirs.inertia, atol=1e-9)


def test_forward_kinematics_matches_the_mjcf_within_1mm(kin, urdf_model, mj):
    """Each link frame and the bucket pivot: URDF (pinocchio) against MJCF (pinocchio and
    MuJoCo) at N_CONFIGS random joint angles; the sensor frames against MuJoCo's sites and
    cameras."""
    u_data, m_model = urdf_model.createData(), kin.model
    m_data = m_model.createData()
    model = mj[0]
    worst = {'pos': 0.0, 'rot': 0.0, 'pivot': 0.0, 'sensor': 0.0}
    for q in configs(kin):
        pin.framesForwardKinematics(urdf_model, u_data, urdf_q(urdf_model, q))
        pin.framesForwardKinematics(m_model, m_data, q)
        data = mujoco_fk(mj, q)
        for link in LINKS:
            u = u_data.oMf[urdf_model.getFrameId(link, pin.FrameType.BODY)]
            m = m_data.oMf[m_model.getFrameId(link, pin.FrameType.BODY)]
            b = model.body(link).id
            worst['pos'] = max(worst['pos'], np.linalg.norm(u.translation - m.translation),
                               np.linalg.norm(u.translation - data.xpos[b]))
            worst['rot'] = max(worst['rot'], rot_err(u.rotation, m.rotation),
                               rot_err(u.rotation, data.xmat[b].reshape(3, 3)))
        pivot = u_data.oMf[urdf_model.getFrameId('bucket', pin.FrameType.BODY)]
        task = kin.fk(q)
        worst['pivot'] = max(worst['pivot'], np.linalg.norm(pivot.translation - task[:3]))
        # The bucket's pitch: its x axis turned about y by q = boom + stick + bucket.
        pitch_rot = pin.exp3(np.array([0.0, task[3], 0.0]))
        swing_rot = pin.exp3(np.array([0.0, 0.0, q[0]]))
        worst['rot'] = max(worst['rot'], rot_err(pivot.rotation, swing_rot @ pitch_rot))
        for name in SENSOR_FRAMES:
            u = u_data.oMf[urdf_model.getFrameId(name, pin.FrameType.BODY)]
            if name.endswith('_optical'):
                c = model.camera(name[:-len('_optical')]).id
                pos, rot = data.cam_xpos[c], data.cam_xmat[c].reshape(3, 3) @ OPTICAL
            else:
                s = model.site(name).id
                pos, rot = data.site_xpos[s], data.site_xmat[s].reshape(3, 3)
            worst['sensor'] = max(worst['sensor'], np.linalg.norm(u.translation - pos),
                                  1e3 * rot_err(u.rotation, rot))  # 1 mrad counts as 1 mm
    print(f'worst over {N_CONFIGS} configurations: ' + ', '.join(
        f'{k} {v:.2e}' for k, v in worst.items()))
    assert worst['pos'] < POS_TOL and worst['pivot'] < POS_TOL and worst['sensor'] < POS_TOL
    assert worst['rot'] < ROT_TOL


def test_gravity_torques_match_the_mjcfs(kin, urdf_model):
    data = urdf_model.createData()
    for q in configs(kin, 50, seed=3):
        tau = pin.computeGeneralizedGravity(urdf_model, data, urdf_q(urdf_model, q))
        np.testing.assert_allclose(tau, kin.gravity_torques(q), rtol=1e-9, atol=1e-6)


def _expected_visuals(model):
    """Per MJCF geom, in order: (kind, dims, local offset along the geom's z) of each shape."""
    out = []
    t = mujoco.mjtGeom
    for g in range(model.ngeom):
        size, kind = model.geom_size[g], model.geom_type[g]
        if kind == t.mjGEOM_BOX:
            out.append((g, 'Box', 2.0 * size[:3], 0.0))
        elif kind == t.mjGEOM_CAPSULE:
            out.append((g, 'Cylinder', np.array([size[0], 2.0 * size[1]]), 0.0))
            out.append((g, 'Sphere', np.array([size[0]]), size[1]))
            out.append((g, 'Sphere', np.array([size[0]]), -size[1]))
        else:
            raise AssertionError(f'the test knows boxes and capsules, not geom type {kind}')
    return out


def _dims(geometry):
    name = type(geometry).__name__
    if name == 'Box':
        return np.asarray(geometry.halfSide) * 2.0
    if name == 'Cylinder':
        return np.array([geometry.radius, 2.0 * geometry.halfLength])
    return np.array([geometry.radius])


def test_visuals_look_like_the_mjcf_geoms(kin, text, urdf_model, mj):
    """Every visual sits where MuJoCo puts its geom, with its size and colour."""
    geoms = pin.buildGeomFromUrdfString(urdf_model, text, pin.GeometryType.VISUAL)
    g_data = pin.GeometryData(geoms)
    u_data = urdf_model.createData()
    model = mj[0]
    expected = _expected_visuals(model)
    assert len(geoms.geometryObjects) == len(expected)
    worst = 0.0
    for q in configs(kin, 40, seed=7):
        pin.framesForwardKinematics(urdf_model, u_data, urdf_q(urdf_model, q))
        pin.updateGeometryPlacements(urdf_model, u_data, geoms, g_data)
        data = mujoco_fk(mj, q)
        for obj, placement, (g, kind, dims, offset) in zip(geoms.geometryObjects,
                                                           g_data.oMg, expected):
            assert type(obj.geometry).__name__ == kind
            assert urdf_model.frames[obj.parentFrame].name == model.body(model.geom_bodyid[g]).name
            np.testing.assert_allclose(_dims(obj.geometry), dims, atol=1e-9)
            np.testing.assert_allclose(obj.meshColor, model.geom_rgba[g], atol=1e-4)
            rot = data.geom_xmat[g].reshape(3, 3)
            pos = data.geom_xpos[g] + rot[:, 2] * offset
            worst = max(worst, np.linalg.norm(placement.translation - pos))
            if kind != 'Sphere':
                worst = max(worst, 1e3 * rot_err(placement.rotation, rot))
    assert worst < POS_TOL, f'a visual is {worst:.2e} m (or mrad) off its MuJoCo geom'


def test_rpy_round_trips():
    rng = np.random.default_rng(0)
    for _ in range(200):
        q = rng.normal(size=4)
        rot = quat_to_matrix(q)
        r, p, y = matrix_to_rpy(rot)
        back = pin.rpy.rpyToMatrix(r, p, y)
        assert rot_err(back, rot) < 1e-9
    for pitch in (math.pi / 2, -math.pi / 2):  # gimbal lock
        rot = pin.rpy.rpyToMatrix(0.3, pitch, -0.2)
        assert rot_err(pin.rpy.rpyToMatrix(*matrix_to_rpy(rot)), rot) < 1e-9


def test_base_pose_is_the_mjcfs():
    pos, quat = base_pose()
    assert pos == (0.0, 0.0, 0.0) and quat == (0.0, 0.0, 0.0, 1.0)


def test_main_prints_the_urdf(capsys, text):
    assert urdf_mod.main([]) == 0
    assert capsys.readouterr().out == text


def _write(tmp_path, body: str) -> str:
    path = tmp_path / 'm.xml'
    path.write_text(f'<mujoco><worldbody><body name="base_link">{body}</body></worldbody>'
                    '</mujoco>')
    return str(path)


def test_what_urdf_cannot_say_is_refused_with_a_reason(tmp_path):
    with pytest.raises(ValueError, match='ellipsoid|ELLIPSOID'):
        mjcf_to_urdf(_write(tmp_path, '<geom type="ellipsoid" size="1 2 3"/>'))
    with pytest.raises(ValueError, match='anchored'):
        mjcf_to_urdf(_write(tmp_path, '<geom type="box" size="1 1 1"/><body name="a">'
                                      '<joint name="j" pos="1 0 0" axis="0 1 0"/>'
                                      '<geom type="box" size="1 1 1"/></body>'))
    with pytest.raises(ValueError, match='2 joints'):
        mjcf_to_urdf(_write(tmp_path, '<geom type="box" size="1 1 1"/><body name="a">'
                                      '<joint name="j1" axis="0 1 0"/><joint name="j2"/>'
                                      '<geom type="box" size="1 1 1"/></body>'))
