"""Tests of the kinematics core against MuJoCo, pinocchio and finite differences (no ROS).

MuJoCo runs the same MJCF independently of pinocchio, so agreement with it checks both the
pinocchio import of the model and the closed-form / vectorised code built on top of it.
"""
import math
import warnings

from excavator_description import paths
from excavator_description.kinematics import JOINT_NAMES, TASK_DIMS
import mujoco
import numpy as np
import pinocchio as pin
import pytest

G = 9.81


@pytest.fixture(scope='module')
def scene():
    """Return MuJoCo model and data of scene.xml and the qpos / dof addresses of the joints."""
    model = mujoco.MjModel.from_xml_path(str(paths.scene_path()))
    data = mujoco.MjData(model)
    jids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in JOINT_NAMES]
    qadr = np.array([model.jnt_qposadr[j] for j in jids])
    dadr = np.array([model.jnt_dofadr[j] for j in jids])
    return model, data, qadr, dadr


def random_configs(kin, n, seed):
    """Return n joint configurations [rad] uniform within the limits (swing in [-pi, pi])."""
    rng = np.random.default_rng(seed)
    cols = [rng.uniform(-math.pi, math.pi, n)]
    cols += [rng.uniform(kin.lower[i], kin.upper[i], n) for i in (1, 2, 3)]
    return np.column_stack(cols)


def mujoco_task_pose(scene, qj):
    """Pivot position and rotation of body 'bucket' in base_link from MuJoCo kinematics."""
    model, data, qadr, _ = scene
    data.qpos[:] = 0.0
    data.qpos[qadr] = qj
    mujoco.mj_kinematics(model, data)
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, 'base_link')
    bucket = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, 'bucket')
    r_base = data.xmat[base].reshape(3, 3)
    pos = r_base.T @ (data.xpos[bucket] - data.xpos[base])
    rot = r_base.T @ data.xmat[bucket].reshape(3, 3)
    return pos, rot


def wrap(a):
    return (np.asarray(a) + math.pi) % (2.0 * math.pi) - math.pi


# ---------------------------------------------------------------------------------------------
# Model
# ---------------------------------------------------------------------------------------------
def test_model_limits_match_mujoco(kin, scene):
    model, _, _, _ = scene
    assert kin.joint_names == JOINT_NAMES and TASK_DIMS == ('x', 'y', 'z', 'q')
    assert kin.lower[0] == -math.inf and kin.upper[0] == math.inf
    for i, name in enumerate(JOINT_NAMES):
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if i > 0:
            assert kin.lower[i] == pytest.approx(model.jnt_range[j][0], abs=1e-12)
            assert kin.upper[i] == pytest.approx(model.jnt_range[j][1], abs=1e-12)
        assert kin.effort_limit[i] == pytest.approx(model.jnt_actfrcrange[j][1], abs=1e-9)
        nid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, f'velocity_limit:{name}')
        assert kin.velocity_limit[i] == pytest.approx(model.numeric_data[model.numeric_adr[nid]])


def test_only_the_front_swing_branch_is_in_the_workspace(kin):
    # The closed form uses the branch with the pivot in front of the swing axis; check that the
    # other one (arm reaching back over the swing axis) is outside the boom / stick limits.
    b, st = np.meshgrid(np.linspace(kin.lower[1], kin.upper[1], 121),
                        np.linspace(kin.lower[2], kin.upper[2], 121))
    Q = np.column_stack([np.zeros(b.size), b.ravel(), st.ravel(), np.zeros(b.size)])
    forward = kin.fk_batch(Q)[:, 0] - kin.kinematic_constants()['swing_origin'][0]
    assert forward.min() > 0.5


# ---------------------------------------------------------------------------------------------
# Forward kinematics and Jacobian
# ---------------------------------------------------------------------------------------------
def test_fk_matches_mujoco(kin, scene):
    Q = random_configs(kin, 50, seed=1)
    batch = kin.fk_batch(Q)
    for qj, fb in zip(Q, batch):
        pos, rot = mujoco_task_pose(scene, qj)
        f = kin.fk(qj)
        np.testing.assert_allclose(f[:3], pos, rtol=0, atol=1e-9)
        np.testing.assert_allclose(fb[:3], pos, rtol=0, atol=1e-9)
        pitch = math.atan2(-rot[2, 0], rot[2, 2])
        assert abs(wrap(f[3] - pitch)) < 1e-9 and abs(wrap(fb[3] - pitch)) < 1e-9
        # The bucket frame is exactly R_z(swing) R_y(q): no roll, no hidden offsets.
        expected = pin.utils.rotate('z', qj[0]) @ pin.utils.rotate('y', f[3])
        np.testing.assert_allclose(rot, expected, rtol=0, atol=1e-9)


def test_pitch_is_boom_plus_stick_plus_bucket(kin):
    for qj in random_configs(kin, 20, seed=2):
        assert kin.fk(qj)[3] == pytest.approx(qj[1] + qj[2] + qj[3], abs=1e-15)


def test_vectorised_fk_and_jacobian_match_pinocchio(kin):
    Q = random_configs(kin, 100, seed=3)
    # Also outside the limits: the formulas must hold for any configuration.
    Q[50:] += np.random.default_rng(3).uniform(-1.5, 1.5, (50, 4))
    batch = kin.fk_batch(Q)
    jac = kin._jacobian_arrays(Q)
    for qj, fb, jb in zip(Q, batch, jac):
        pin.forwardKinematics(kin.model, kin.data, qj)
        pin.updateFramePlacements(kin.model, kin.data)
        fid = kin.model.getFrameId('bucket', pin.FrameType.BODY)
        np.testing.assert_allclose(fb[:3], kin.data.oMf[fid].translation, rtol=0, atol=1e-9)
        np.testing.assert_allclose(jb, kin.jacobian(qj), rtol=0, atol=1e-9)
        np.testing.assert_allclose(kin._jacobian_scalar(*qj), jb, rtol=0, atol=1e-12)


def test_jacobian_matches_finite_differences(kin):
    h = 1e-6
    for qj in random_configs(kin, 10, seed=4):
        fd = np.column_stack([(kin.fk(qj + h * e) - kin.fk(qj - h * e)) / (2 * h)
                              for e in np.eye(4)])
        np.testing.assert_allclose(kin.jacobian(qj), fd, rtol=0, atol=1e-6)


def test_joint_velocities_reproduce_task_velocity(kin):
    rng = np.random.default_rng(5)
    h = 1e-6
    for qj in random_configs(kin, 20, seed=5):
        v = rng.normal(size=4)
        qd = kin.joint_velocities(qj, v)
        np.testing.assert_allclose(kin.jacobian(qj) @ qd, v, rtol=0, atol=1e-9)
        fd = (kin.fk(qj + h * qd) - kin.fk(qj - h * qd)) / (2 * h)
        np.testing.assert_allclose(fd, v, rtol=0, atol=1e-6)


# ---------------------------------------------------------------------------------------------
# Inverse kinematics
# ---------------------------------------------------------------------------------------------
def test_ik_round_trips_reachable_targets(kin):
    Q = random_configs(kin, 250, seed=6)
    targets = kin.fk_batch(Q)
    for qj, target in zip(Q, targets):
        res = kin.ik(target, kin.nominal)
        assert res.success, res.reason
        back = kin.fk(res.q)
        assert np.linalg.norm(back[:3] - target[:3]) < 1e-6 and res.error < 1e-6
        assert abs(wrap(back[3] - target[3])) < 1e-6
        assert np.all(res.q[1:] >= kin.lower[1:]) and np.all(res.q[1:] <= kin.upper[1:])
        # The solution inside the limits is unique (swing modulo 2 pi): it is the generator.
        np.testing.assert_allclose(res.q[1:], qj[1:], rtol=0, atol=1e-7)
        assert abs(wrap(res.q[0] - qj[0])) < 1e-7


def test_ik_targets_at_the_joint_limits_succeed(kin):
    # FK exactly at a limit comes back a few ulp past it: that must still count as reachable.
    rng = np.random.default_rng(7)
    for i in (1, 2, 3):
        for bound in (kin.lower[i], kin.upper[i]):
            qj = random_configs(kin, 1, seed=int(rng.integers(1000)))[0]
            qj[i] = bound
            res = kin.ik(kin.fk(qj), kin.nominal)
            assert res.success, res.reason
            assert kin.lower[i] <= res.q[i] <= kin.upper[i]


def test_ik_pitch_is_taken_modulo_two_pi(kin):
    qj = kin.nominal + np.array([0.3, 0.1, -0.2, 0.4])
    target = kin.fk(qj)
    res = kin.ik(target + np.array([0, 0, 0, 2 * math.pi]), kin.nominal)
    assert res.success, res.reason
    np.testing.assert_allclose(res.q, qj, atol=1e-9)


def test_ik_seed_mode_runs_dls_newton(kin):
    rng = np.random.default_rng(8)
    Q = random_configs(kin, 40, seed=8)
    for qj, target in zip(Q, kin.fk_batch(Q)):
        seed = qj + rng.uniform(-0.3, 0.3, 4)
        res = kin.ik(target, seed, start='seed')
        assert res.success, res.reason
        assert res.iterations > 0
        np.testing.assert_allclose(res.q, kin.ik(target, seed).q, atol=1e-8)
        # A far seed (swing half a turn away) still ends at the right answer via the fallback.
        far = kin.ik(target, kin.nominal + np.array([qj[0] + math.pi, 0, 0, 0]), start='seed')
        assert far.success, far.reason
        assert np.linalg.norm(kin.fk(far.q)[:3] - target[:3]) < 1e-6


def test_swing_is_chosen_near_the_seed(kin):
    qj = kin.nominal + np.array([3.0, 0, 0, 0])
    target = kin.fk(qj)
    for turns in (-2, 1, 3):
        seed = kin.nominal + np.array([3.0 + 2 * math.pi * turns + 0.2, 0, 0, 0])
        res = kin.ik(target, seed)
        assert res.success
        assert res.q[0] == pytest.approx(3.0 + 2 * math.pi * turns, abs=1e-9)


def test_out_of_reach_is_reported(kin):
    res = kin.ik([20.0, 0.0, 1.0, 1.0], kin.nominal)
    assert not res.success
    assert 'out of reach' in res.reason and f'{kin.max_reach:.4g} m' in res.reason
    np.testing.assert_array_equal(res.q, kin.nominal)


def limit_violating_target(kin, joint, delta):
    """Task target of a configuration that is inside the limits except joint += delta."""
    qj = kin.nominal.copy()
    qj[0] = 0.4
    bound = kin.upper[joint] if delta > 0 else kin.lower[joint]
    qj[joint] = bound + delta
    return qj, kin.fk(qj)


@pytest.mark.parametrize('joint, delta', [(1, 0.15), (1, -0.15), (2, 0.2), (2, -0.25),
                                          (3, 0.3), (3, -0.3)])
def test_reachable_only_past_a_limit_is_reported_not_clamped(kin, joint, delta):
    qj, target = limit_violating_target(kin, joint, delta)
    res = kin.ik(target, kin.nominal)
    assert not res.success
    name = JOINT_NAMES[joint]
    side = 'upper' if delta > 0 else 'lower'
    bound = kin.upper[joint] if delta > 0 else kin.lower[joint]
    assert f'{name} = {qj[joint]:.4g} rad, past its {side} limit {bound:.4g} rad' in res.reason
    np.testing.assert_array_equal(res.q, kin.nominal)


def test_stretched_arm(kin):
    # Boom and stick collinear (stick = 0) is a singularity outside the stick limits.
    c = kin.kinematic_constants()
    foot = c['swing_origin'] + c['boom_origin']
    for extra, words in ((0.0, 'stick_joint = 0 rad, past its lower limit'),
                         (-1e-6, 'past its lower limit'), (1e-6, 'out of reach')):
        target = np.array([foot[0] + kin.max_reach + extra, 0.0, foot[2], 0.0])
        res = kin.ik(target, kin.nominal)
        assert not res.success and words in res.reason, res.reason
        assert np.all(np.isfinite(res.q))
    # The DLS rates stay finite at the singular configuration and match J in its range.
    qj = np.array([0.2, 0.3, 0.0, 0.5])
    J = kin.jacobian(qj)
    assert np.linalg.svd(J, compute_uv=False)[-1] < 1e-12
    rng = np.random.default_rng(9)
    for _ in range(5):
        v_range = J @ rng.normal(size=4)
        qd = kin.joint_velocities(qj, v_range)
        assert np.all(np.isfinite(qd))
        np.testing.assert_allclose(J @ qd, v_range, atol=1e-2 * np.linalg.norm(v_range))
    # Along the singular direction (radial from the boom foot): finite and bounded.
    radial = np.array([math.cos(0.2) * math.cos(0.3), math.sin(0.2) * math.cos(0.3),
                       -math.sin(0.3), 0.0])
    qd = kin.joint_velocities(qj, radial)
    assert np.all(np.isfinite(qd)) and np.linalg.norm(qd) < 100.0


def test_swing_axis(kin):
    # On the swing axis swing is undetermined: it is kept at the seed; for this machine such
    # targets are also behind the reach of the boom/stick limits, which is what is reported.
    c = kin.kinematic_constants()
    seed = kin.nominal + np.array([1.25, 0, 0, 0])
    for dx, z, words in ((0.0, 8.0, 'past its'), (1e-7, 8.0, 'past its'),
                         (0.0, 4.0, 'out of reach'), (0.0, -3.0, 'past its')):
        target = np.array([c['swing_origin'][0] + dx, c['swing_origin'][1], z, 1.0])
        res = kin.ik(target, seed)
        assert not res.success and words in res.reason, res.reason
        if dx == 0.0:
            assert 'swing axis' in res.reason and '1.25 rad' in res.reason
        assert np.all(np.isfinite(res.q))
        traj = kin.ik_trajectory(np.vstack([target, target]), None, seed)
        assert not traj.success and traj.bad_index == 0 and words in traj.reason
    # Rates at a configuration with the pivot on the swing axis (outside the limits): finite.
    st = math.acos(-c['swing_origin'][0] / c['bucket_origin'][0] - 0.5 / 2.9) - math.pi / 2
    qj = np.array([0.3, math.pi / 2, st, 0.0])
    assert np.hypot(*kin.fk(qj)[:2]) < 1e-9
    qd = kin.joint_velocities(qj, [0.1, 0.2, -0.1, 0.05])
    assert np.all(np.isfinite(qd)) and np.linalg.norm(qd) < 100.0


def test_non_finite_and_bad_shapes(kin):
    for bad in ([math.nan, 0, 2, 0], [6, math.inf, 2, 0]):
        res = kin.ik(bad, kin.nominal)
        assert not res.success and 'not finite' in res.reason
    res = kin.ik([6, 0, 2, 0], [math.nan, 0, 1, 0])
    assert not res.success and 'q_seed' in res.reason
    with pytest.raises(ValueError, match=r'shape \(4,\)'):
        kin.ik([6, 0, 2], kin.nominal)
    with pytest.raises(ValueError, match='shape'):
        kin.fk(np.zeros(3))
    with pytest.raises(ValueError, match='finite'):
        kin.fk([0, math.nan, 1, 0])
    with pytest.raises(ValueError, match='shape'):
        kin.jacobian(np.zeros((4, 1)))
    with pytest.raises(ValueError, match='shape'):
        kin.joint_velocities(kin.nominal, np.zeros(5))
    with pytest.raises(ValueError, match=r'shape \(N, 4\)'):
        kin.ik_trajectory(np.zeros((5, 3)))
    with pytest.raises(ValueError, match='same shape'):
        kin.ik_trajectory(np.zeros((5, 4)), np.zeros((4, 4)))
    with pytest.raises(ValueError, match='shape'):
        kin.gravity_torques(np.zeros(2))
    with pytest.raises(ValueError, match='payload_kg'):
        kin.gravity_torques(kin.nominal, -1.0)


# ---------------------------------------------------------------------------------------------
# Trajectories
# ---------------------------------------------------------------------------------------------
def smooth_trajectory(kin, n, swing0, swing1, seed):
    """Return a smooth joint path in the limits, its task poses and rates (per unit path)."""
    s = np.linspace(0.0, 1.0, n)
    rng = np.random.default_rng(seed)
    lo, hi = kin.lower[1:], kin.upper[1:]
    a, b = rng.uniform(lo + 0.1, hi - 0.1), rng.uniform(lo + 0.1, hi - 0.1)
    Q = np.column_stack([swing0 + (swing1 - swing0) * s, a + np.outer(s, b - a)])
    dQ = np.tile(np.r_[swing1 - swing0, b - a], (n, 1))
    V = np.einsum('nij,nj->ni', kin._jacobian_arrays(Q), dQ)
    return Q, kin.fk_batch(Q), V


def test_trajectory_matches_per_point_ik(kin):
    Q, P, V = smooth_trajectory(kin, 300, -2.0, 2.5, seed=10)
    traj = kin.ik_trajectory(P, V, kin.nominal)
    assert traj.success and traj.bad_index == -1, traj.reason
    prev = kin.nominal
    for i, target in enumerate(P):
        res = kin.ik(target, prev)
        assert res.success
        np.testing.assert_allclose(traj.q[i], res.q, rtol=0, atol=1e-8)
        np.testing.assert_allclose(traj.qd[i], kin.joint_velocities(res.q, V[i]), atol=1e-8)
        prev = res.q
    np.testing.assert_allclose(traj.q, Q, atol=1e-8)
    np.testing.assert_allclose(traj.qd, np.tile(Q[-1] - Q[0], (len(Q), 1)), atol=1e-8)
    assert np.abs(kin.fk_batch(traj.q)[:, :3] - P[:, :3]).max() < 1e-9


def test_trajectory_swing_unwraps_across_pi(kin):
    Q, P, _ = smooth_trajectory(kin, 200, 2.6, 3.9, seed=11)  # crosses +pi
    for offset in (0.0, -2 * math.pi):
        seed = kin.nominal + np.array([2.6 + offset, 0, 0, 0])
        traj = kin.ik_trajectory(P, None, seed)
        assert traj.success, traj.reason
        np.testing.assert_allclose(traj.q[:, 0], Q[:, 0] + offset, atol=1e-9)
        assert np.abs(np.diff(traj.q[:, 0])).max() < 0.05
        np.testing.assert_array_equal(traj.qd, 0.0)


def test_trajectory_reports_the_bad_point(kin):
    _, P, V = smooth_trajectory(kin, 100, 0.0, 1.0, seed=12)
    P = P.copy()
    P[37, :3] = [20.0, 3.0, 1.0]
    P[60, 0] = math.nan
    traj = kin.ik_trajectory(P, V, kin.nominal)
    assert not traj.success and traj.bad_index == 37
    assert 'point 37' in traj.reason and 'out of reach' in traj.reason
    assert np.all(np.isnan(traj.q[[37, 60]]))
    assert np.all(np.isfinite(np.delete(traj.q, [37, 60], 0)))
    ok, idx, reason = kin.check_reach(P)
    assert not ok and idx == 37 and 'out of reach' in reason
    ok, idx, _ = kin.check_reach(np.delete(P, [37, 60], 0))
    assert ok and idx == -1
    _, qlim = limit_violating_target(kin, 2, 0.2)
    ok, idx, reason = kin.check_reach(np.vstack([P[:5], qlim]))
    assert not ok and idx == 5 and 'stick_joint' in reason and 'upper limit' in reason


# ---------------------------------------------------------------------------------------------
# Dynamics
# ---------------------------------------------------------------------------------------------
def test_gravity_matches_mujoco_bias(kin, scene):
    model, data, qadr, dadr = scene
    for qj in random_configs(kin, 20, seed=14):
        data.qpos[:] = 0.0
        data.qvel[:] = 0.0
        data.qpos[qadr] = qj
        mujoco.mj_forward(model, data)
        expected = data.qfrc_bias[dadr]
        tau = kin.gravity_torques(qj)
        np.testing.assert_allclose(tau, expected, rtol=0, atol=1e-6 * np.abs(expected).max())


def test_payload_adds_its_weight_times_the_lever_arm(kin, scene):
    model, data, qadr, dadr = scene
    mass = 1500.0
    bucket = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, 'bucket')
    boom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, 'boom')
    for qj in random_configs(kin, 10, seed=15):
        data.qpos[:] = 0.0
        data.qpos[qadr] = qj
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        point = data.xpos[bucket] + data.xmat[bucket].reshape(3, 3) @ np.array([0.8, 0.0, 0.4])
        jacp = np.zeros((3, model.nv))
        mujoco.mj_jac(model, data, jacp, None, point, bucket)
        delta = kin.gravity_torques(qj, mass) - kin.gravity_torques(qj)
        # Holding a point mass takes J_z^T m g (z up), all four joints.
        np.testing.assert_allclose(delta, mass * G * jacp[2, dadr], rtol=1e-9, atol=1e-6)
        # At the boom that is m g times the horizontal lever arm from the boom axis, negative
        # because a positive boom angle lowers the boom.
        forward = np.array([math.cos(qj[0]), math.sin(qj[0]), 0.0])
        lever = (point - data.xpos[boom]) @ forward
        assert delta[1] == pytest.approx(-mass * G * lever, rel=1e-9)
        assert delta[0] == pytest.approx(0.0, abs=1e-6)
    assert kin.model.inertias[kin.model.getJointId('bucket_joint')].mass == pytest.approx(850.0)


def test_inverse_dynamics_matches_mujoco_inverse(kin):
    model = mujoco.MjModel.from_xml_path(str(paths.model_path()))
    model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(16)
    damping = model.dof_damping.copy()
    for qj in random_configs(kin, 10, seed=16):
        qd, qdd = rng.normal(size=4) * 0.5, rng.normal(size=4)
        data.qpos[:], data.qvel[:], data.qacc[:] = qj, qd, qdd
        for with_damping in (False, True):
            model.dof_damping[:] = damping if with_damping else 0.0
            mujoco.mj_inverse(model, data)
            expected = data.qfrc_inverse.copy()
            tau = kin.inverse_dynamics(qj, qd, qdd, include_damping=with_damping)
            np.testing.assert_allclose(tau, expected, rtol=0, atol=1e-6 * np.abs(expected).max())
        np.testing.assert_allclose(kin.inverse_dynamics(qj, np.zeros(4), np.zeros(4), 700.0),
                                   kin.gravity_torques(qj, 700.0), atol=1e-6)


def test_effort_is_clipped_only_by_clip_effort(kin):
    qj = kin.nominal
    tau = kin.inverse_dynamics(qj, np.zeros(4), np.array([5.0, 40.0, -40.0, 60.0]))
    assert np.any(np.abs(tau) > kin.effort_limit)
    clipped = kin.clip_effort(tau)
    np.testing.assert_array_equal(clipped, np.clip(tau, -kin.effort_limit, kin.effort_limit))
    assert np.all(np.abs(clipped) <= kin.effort_limit)


def test_huge_finite_input_is_reported_without_warnings(kin):
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        res = kin.ik([1e308, 1e308, 0.0, 0.0], kin.nominal)
        assert not res.success and 'out of reach' in res.reason
        traj = kin.ik_trajectory(np.array([kin.fk(kin.nominal), [1e308, -1e308, 0.0, 1e300]]))
        assert not traj.success and traj.bad_index == 1 and 'out of reach' in traj.reason
