"""Tests of the simulator's core (no ROS): brakes, payload, limits, sensors."""
import math

from excavator_sim.scene import JOINT_NAMES, Scene, SceneConfig
from excavator_sim.sensors import LaserConfig, PlanarLaser
import mujoco
import numpy as np
import pytest


@pytest.fixture(scope='module')
def scene():
    return Scene()


def test_full_bucket_at_start(scene):
    scene.reset()
    counts = scene.payload_status()
    assert counts['total'] >= 100
    assert counts['in_bucket'] == counts['total']


def test_brakes_hold_pose_without_commands(scene):
    """With no effort commands the brakes hold: the pivot drifts < 1 cm in 10 s of sim time."""
    scene.reset()
    start = scene.bucket_pivot()
    scene.step(int(10.0 / scene.model.opt.timestep))
    assert scene.braked
    assert np.linalg.norm(scene.bucket_pivot() - start) < 0.01
    assert scene.payload_status()['in_bucket'] == scene.config.n_particles


def test_the_site_sleeps_at_rest_under_the_brakes(scene):
    """Braked and still for sleep_window: the steps only advance the time, nothing moves."""
    scene.reset()
    dt = scene.model.opt.timestep
    scene.step(int(0.3 / dt))
    assert scene.braked and scene.asleep
    pts, q, t = scene.particle_positions().copy(), scene.joint_state()[0], scene.time
    scene.step(500)
    assert scene.time == pytest.approx(t + 500 * dt)
    assert np.array_equal(scene.particle_positions(), pts)
    assert np.array_equal(scene.joint_state()[0], q) and not scene.data.qvel.any()
    assert scene.payload_status()['in_bucket'] == scene.config.n_particles


def test_a_command_a_truck_move_or_a_write_to_the_state_wakes_the_site(scene):
    rest = int(0.3 / scene.model.opt.timestep)
    scene.reset()
    scene.step(rest)
    assert scene.asleep
    scene.set_command(scene.data.qfrc_bias[scene.dadr])  # hold the arm against gravity
    scene.step(1)
    assert not scene.asleep and not scene.braked
    scene.reset()
    scene.step(rest)
    assert scene.asleep
    scene.set_truck_pose(1.0, 6.5, 0.0)
    assert not scene.asleep
    scene.step(rest)
    assert scene.asleep and scene.truck_pose()[1] == pytest.approx(6.5)
    # A kick to a particle written straight into the data: it moves on the next steps.
    z = scene.particle_positions()[0, 2]
    scene.data.qvel[scene.particle_dadr[0] + 2] = 1.0
    scene.step(5)
    assert not scene.asleep
    assert scene.particle_positions()[0, 2] > z + 0.005
    scene.reset()


def test_the_site_does_not_sleep_while_the_payload_moves(scene):
    """Dump, then stop commanding: the brakes hold, but the site sleeps only once all is still."""
    scene.reset()
    q0 = scene.joint_state()[0]
    _drive(scene, [q0[0], q0[1], q0[2], scene.lower[3] + 0.05], 2.0)
    moving = 0
    for _ in range(int(4.0 / scene.model.opt.timestep)):
        scene.step(1)
        speed = np.abs(scene.data.qvel) * scene.model.dof_length
        if speed.max() > scene.config.sleep_tolerance:
            moving += 1
            assert not scene.asleep
    assert scene.braked and moving > 0
    scene.reset()


def test_a_sleep_only_delays_the_physics():
    """The same commands after a sleep of 1 s give the same motion, bit for bit."""
    awake = Scene(SceneConfig(sleep_tolerance=0.0))
    sleeper = Scene(SceneConfig())
    window = int(round(sleeper.config.sleep_window / sleeper.model.opt.timestep))
    awake.step(window)
    sleeper.step(window)
    assert sleeper.asleep and not awake.asleep
    sleeper.step(500)
    q0, commands = awake.joint_state()[0], []
    for i in range(500):
        q, qd, _ = awake.joint_state()
        target = q0 + [0.2 * i / 500, 0.0, 0.0, 0.0]
        commands.append(awake.set_command(awake.data.qfrc_bias[awake.dadr] + np.array(
            [4e5, 6e6, 3e6, 8e5]) * (target - q) - np.array([1e5, 1.5e6, 6e5, 1e5]) * qd))
        awake.step(1)
    for tau in commands:
        sleeper.set_command(tau)
        sleeper.step(1)
    assert np.array_equal(sleeper.data.qpos, awake.data.qpos)
    assert np.array_equal(sleeper.data.qvel, awake.data.qvel)


def test_sleep_off_steps_the_resting_physics():
    scene = Scene(SceneConfig(sleep_tolerance=0.0))
    scene.step(int(0.5 / scene.model.opt.timestep))
    assert scene.braked and not scene.asleep
    assert scene.payload_status()['in_bucket'] == scene.config.n_particles
    with pytest.raises(ValueError, match='sleep_tolerance'):
        Scene(SceneConfig(sleep_tolerance=-1.0, n_particles=0))


def test_zero_effort_lets_the_arm_fall(scene):
    """Zero efforts are a command like any other: gravity wins, the brakes stay off."""
    scene.reset()
    start = scene.bucket_pivot()
    for _ in range(250):
        scene.set_command([0.0, 0.0, 0.0, 0.0])
        scene.step(1)
    assert not scene.braked
    assert scene.bucket_pivot()[2] < start[2] - 0.05


def _drive(scene, target, seconds, kp=(4e5, 6e6, 3e6, 8e5), kd=(1e5, 1.5e6, 6e5, 1e5)):
    """A plain joint PD with gravity compensation from MuJoCo, as a stand-in controller."""
    kp, kd = np.array(kp), np.array(kd)
    for _ in range(int(seconds / scene.model.opt.timestep)):
        q, qd, _ = scene.joint_state()
        bias = scene.data.qfrc_bias[scene.dadr]
        scene.set_command(bias + kp * (np.asarray(target) - q) - kd * qd)
        scene.step(1)


def test_payload_stays_in_a_still_bucket_and_spills_when_turned_over(scene):
    scene.reset()
    q0 = scene.joint_state()[0]
    _drive(scene, q0, 3.0)
    assert scene.payload_status()['in_bucket'] == scene.config.n_particles
    # Open the bucket fully: q = boom + stick + bucket drops from 3.1 rad to about 0.3 rad,
    # the mouth faces down and the load falls to the ground in front of the machine.
    _drive(scene, [q0[0], q0[1], q0[2], scene.lower[3] + 0.05], 6.0)
    counts = scene.payload_status()
    assert counts['in_bucket'] <= 0.05 * counts['total'], counts
    assert counts['spilled'] >= 0.9 * counts['total'], counts


def test_speed_limits_are_enforced(scene):
    scene.reset()
    # Swing right, away from the truck on the left, at full torque with the arm held: without
    # the limit the swing would pass 1.3 rad/s after 4 s.
    scene.set_truck_pose(1.0, 6.0, 0.0)
    q0 = scene.joint_state()[0]
    peak = 0.0
    for _ in range(2000):
        q, qd, _ = scene.joint_state()
        hold = scene.data.qfrc_bias[scene.dadr] + 5e6 * (q0 - q) - 1e6 * qd
        scene.set_command(np.where([True, False, False, False], -scene.effort_limit, hold))
        scene.step(1)
        peak = max(peak, abs(scene.joint_state()[1][0]))
    assert peak == pytest.approx(scene.velocity_limit[0], rel=1e-6)
    assert math.degrees(scene.velocity_limit[0]) <= 68.5


def test_bad_commands_are_refused_and_nothing_is_applied(scene):
    scene.reset()
    scene.set_command([1.0, 2.0, 3.0, 4.0])
    for bad in ([1.0, 2.0, 3.0], [0.0] * 5, [math.nan, 0.0, 0.0, 0.0], [math.inf] * 4):
        with pytest.raises(ValueError):
            scene.set_command(bad)
    assert scene._command.tolist() == [1.0, 2.0, 3.0, 4.0]


def test_efforts_are_clipped_to_the_model_limits(scene):
    applied = scene.set_command([1e9, -1e9, 0.0, 1e9])
    assert applied[0] == scene.effort_limit[0]
    assert applied[1] == -scene.effort_limit[1]
    assert applied[3] == scene.effort_limit[3]


@pytest.mark.parametrize('pose, words', [
    ((30.0, 0.0, 0.0), 'arena'),
    ((1.0, 2.0, 0.0), 'overlap'),
    ((math.nan, 6.0, 0.0), 'finite'),
])
def test_truck_poses_out_of_the_arena_are_refused(scene, pose, words):
    before = scene.truck_pose()
    with pytest.raises(ValueError, match=words):
        scene.set_truck_pose(*pose)
    assert scene.truck_pose() == before


def test_truck_pose_round_trip(scene):
    scene.set_truck_pose(-2.0, -6.5, 0.4)
    x, y, yaw = scene.truck_pose()
    assert (x, y) == pytest.approx((-2.0, -6.5))
    assert yaw == pytest.approx(0.4)
    scene.reset()


def test_laser_sees_the_truck_wall_where_it_is():
    """Noise-free scan: echoes from the truck lie on its bed wall facing the machine."""
    scene = Scene(SceneConfig(truck_pose=(1.0, 6.0, 0.0), n_particles=0))
    laser = PlanarLaser(scene.model, 'laser_upper', LaserConfig(noise_std=0.0))
    ranges = laser.scan(scene.data)
    assert ranges.shape == (1081,)
    site = scene.data.site_xpos[laser.site_id]
    angles = laser.config.angle_min + np.arange(1081) * laser.config.angle_increment
    hit = np.isfinite(ranges)
    pts = site[:2] + ranges[hit, None] * np.stack([np.cos(angles[hit]), np.sin(angles[hit])], 1)
    on_truck = (pts[:, 1] > 4.0) & (np.abs(pts[:, 0] - 1.0) < 2.7)
    assert on_truck.sum() > 50
    # The bed's right wall (its outer face at truck y = -1.2) faces the machine.
    assert np.abs(pts[on_truck, 1] - (6.0 - 1.2)).max() < 1e-3


def test_state_vector_round_trip(scene):
    scene.reset()
    state = scene.state_vector()
    other = Scene(SceneConfig(n_particles=scene.config.n_particles, settle_time=0.0))
    assert other.apply_state_vector(state) == pytest.approx(0.0)
    assert np.allclose(other.data.xpos, scene.data.xpos)
    with pytest.raises(ValueError, match='n_particles'):
        Scene(SceneConfig(n_particles=3, settle_time=0.0)).apply_state_vector(state)


def test_a_state_vector_moves_the_cameras_with_the_arm(scene):
    """The stereo process renders from the cameras' poses: they must follow the joints of the
    state it applies (a camera left at the start pose renders a stale view of a moving arm)."""
    scene.reset()
    d = scene.data
    d.qpos[scene._joint_qpos] = [1.4, -1.0, 1.9, 0.0]
    mujoco.mj_forward(scene.model, d)
    state = scene.state_vector()
    other = Scene(SceneConfig(n_particles=scene.config.n_particles, settle_time=0.0))
    other.apply_state_vector(state)
    for name in ('stereo_left', 'boom_stereo_left'):
        cid = scene.model.camera(name).id
        assert np.allclose(other.data.cam_xpos[cid], d.cam_xpos[cid], atol=1e-9), name
        assert np.allclose(other.data.cam_xmat[cid], d.cam_xmat[cid], atol=1e-9), name
    scene.reset()


def test_joint_names_match_the_model(scene):
    assert [scene.model.joint(int(i)).name for i in
            [scene.model.joint(n).id for n in JOINT_NAMES]] == list(JOINT_NAMES)


def test_clearance_and_contacts_between_machine_and_truck():
    scene = Scene(SceneConfig(n_particles=0, settle_time=0.0))
    far = scene.clearance()
    assert 3.0 < far['bucket_truck'] < 5.0 and far['contacts'] == 0
    # Park the truck under the bucket, the bed's walls through it: penetration and contacts.
    scene.set_truck_pose(7.5, 0.0, math.pi / 2)
    scene.step(1)
    near = scene.clearance()
    assert near['bucket_truck'] < 0.0
    assert near['contacts'] > 0
