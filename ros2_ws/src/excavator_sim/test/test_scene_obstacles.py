"""Obstacles and the gliding truck in the simulator's core (no ROS).

Upright cylinders on mocap slots: their geoms take the size asked for, they move at their
velocity in sim time, the lasers see them and the cameras show them (from the state vector, as
the stereo process does), the machine touches them (contacts and clearance), poses over the
machine or the truck are refused, and a reset removes them. The truck glides to a new pose over
truck_move_time on a quintic smoothstep, with its load.
"""
import math

from excavator_sim.scene import (OBSTACLE_RADIUS, Scene, SceneConfig, smoothstep5,
                                 state_layout)
from excavator_sim.sensors import LaserConfig, PlanarLaser, StereoRig
import mujoco
import numpy as np
import pytest

DT = 0.002  # [s] the scene file's step


def _place(scene, *cylinders):
    """set_obstacles from (x, y, radius, height[, vx, vy]) tuples."""
    rows = [tuple(c) + (0.0, 0.0)[:6 - len(c)] for c in cylinders]
    cols = list(zip(*rows)) if rows else [()] * 6
    scene.set_obstacles(*cols)


@pytest.fixture(scope='module')
def bare():
    """No payload: the obstacles and the machine alone."""
    return Scene(SceneConfig(n_particles=0, settle_time=0.0))


def test_placing_sets_the_geoms_and_the_render_state_carries_them(bare):
    scene = bare
    scene.reset()
    _place(scene, (8.0, 3.0, 0.3, 2.0), (-6.0, -5.0, 1.2, 4.0, 1.4, 0.0))
    m, d = scene.model, scene.data
    for i, (x, y, r, h) in enumerate([(8.0, 3.0, 0.3, 2.0), (-6.0, -5.0, 1.2, 4.0)]):
        g = scene.obstacle_geoms[i]
        assert m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CYLINDER
        assert m.geom_size[g][:2] == pytest.approx([r, h / 2])
        assert m.geom_rbound[g] == pytest.approx(math.hypot(r, h / 2))
        assert m.geom_aabb[g] == pytest.approx([0, 0, 0, r, r, h / 2])
        body = m.geom_bodyid[g]
        assert m.bvh_aabb[m.body_bvhadr[body]] == pytest.approx([0, 0, 0, r, r, h / 2])
        assert m.geom_contype[g] == 1 and m.geom_conaffinity[g] == 1
        # Standing on the ground: the centre at half its height.
        assert d.geom_xpos[g] == pytest.approx([x, y, h / 2])
    for g in scene.obstacle_geoms[2:]:  # free slots: under the ground, touching nothing
        assert m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0
        assert d.geom_xpos[g][2] < -10.0
    o = scene.obstacles()
    assert list(o['id']) == [0, 1] and list(o['vx']) == [0.0, 1.4]
    assert 'moving at (1.40, 0.00) m/s' in scene.describe_obstacles()
    # The stereo process and render_gif rebuild the scene from the state vector.
    state = scene.state_vector()
    assert state_layout(state) == (0, 8)
    other = Scene(SceneConfig(n_particles=0, settle_time=0.0))
    other.apply_state_vector(state)
    for g in scene.obstacle_geoms:
        assert other.model.geom_size[g] == pytest.approx(m.geom_size[g])
        assert other.model.geom_rbound[g] == pytest.approx(m.geom_rbound[g])
        assert other.data.geom_xpos[g] == pytest.approx(d.geom_xpos[g])
    # A vector from before the obstacles (no slots, no tag) still renders: with none.
    old = state[:1 + m.nq + 7]
    assert state_layout(old) == (0, 0)
    other.apply_state_vector(old)
    assert not len(other.obstacles()['id'])
    with pytest.raises(ValueError, match='max_obstacles'):
        Scene(SceneConfig(n_particles=0, settle_time=0.0, max_obstacles=2)
              ).apply_state_vector(state)
    scene.reset()


def test_an_obstacle_moves_at_its_velocity_in_sim_time(bare):
    scene = bare
    scene.reset()
    _place(scene, (10.0, 10.0, 0.3, 1.8, 1.4, -0.5), (-8.0, 0.0, 0.3, 1.8))
    t0 = scene.time
    for _ in range(3):
        scene.step(250)
        t = scene.time
        o = scene.obstacles()
        assert (o['x'][0], o['y'][0]) == pytest.approx((10.0 + 1.4 * (t - t0),
                                                        10.0 - 0.5 * (t - t0)), abs=1e-9)
        assert (o['x'][1], o['y'][1]) == (-8.0, 0.0)
        assert not scene.asleep  # something moves: the site stays awake
    assert t - t0 == pytest.approx(1.5)
    # Fixed obstacles alone let the site at rest sleep.
    _place(scene, (-8.0, 0.0, 0.3, 1.8))
    scene.step(int(0.3 / DT))
    assert scene.asleep
    scene.reset()


def _range_at(laser, ranges, bearing):
    """The range of the beam nearest a bearing [rad] in the laser's frame."""
    i = int(round((bearing - laser.config.angle_min) / laser.config.angle_increment))
    return float(ranges[i])


@pytest.mark.parametrize('height, seen_by', [(3.0, ('upper', 'lower')), (2.0, ('lower',))])
def test_the_lasers_see_a_pole(height, seen_by):
    """A pole 3 m tall crosses both scan planes (2.4 m and 1.9 m up); one of 2 m only the
    lower. Where it is seen, the range at its bearing is its distance less its radius."""
    scene = Scene(SceneConfig(n_particles=0, settle_time=0.0))
    pole, radius = np.array([8.0, 3.0]), 0.3
    for name in ('upper', 'lower'):
        laser = PlanarLaser(scene.model, f'laser_{name}', LaserConfig(noise_std=0.0))
        site = scene.data.site_xpos[laser.site_id][:2]
        bearing = math.atan2(*(pole - site)[::-1])  # the site's x axis is base_link's here
        before = _range_at(laser, laser.scan(scene.data), bearing)
        _place(scene, (pole[0], pole[1], radius, height))
        after = _range_at(laser, laser.scan(scene.data), bearing)
        expected = float(np.linalg.norm(pole - site)) - radius
        if name in seen_by:
            assert before > expected + 1.0
            assert after == pytest.approx(expected, abs=0.005)
        else:
            assert after == before
        scene.reset()


def _green(image) -> int:
    """Pixels of the obstacles' high-visibility green (scene.xml's obstacle_mat)."""
    px = image.astype(int)
    return int(((px[:, :, 1] > 120) & (px[:, :, 1] > 1.3 * px[:, :, 0])
                & (px[:, :, 1] > 2 * px[:, :, 2])).sum())


def test_the_stereo_cameras_render_a_pole_sent_in_the_state_vector(bare):
    """As the stereo process does: a scene of its own, rebuilt from the state vector."""
    scene = bare
    scene.reset()
    other = Scene(SceneConfig(n_particles=0, settle_time=0.0))
    rig = StereoRig(other.model, 160, 120)
    try:
        assert [_green(i) for i in rig.render(other.data)] == [0, 0]
        _place(scene, (9.0, 3.0, 0.4, 3.0))
        other.apply_state_vector(scene.state_vector())
        assert all(_green(i) > 100 for i in rig.render(other.data))
        scene.reset()
        other.apply_state_vector(scene.state_vector())
        assert [_green(i) for i in rig.render(other.data)] == [0, 0]
    finally:
        rig.close()


def _drive(scene, target, seconds, kp=(4e5, 6e6, 3e6, 8e5), kd=(1e5, 1.5e6, 6e5, 1e5)):
    """A joint PD with gravity compensation (as in test_scene.py); yields after each step."""
    kp, kd = np.array(kp), np.array(kd)
    for _ in range(int(seconds / DT)):
        q, qd, _ = scene.joint_state()
        bias = scene.data.qfrc_bias[scene.dadr]
        scene.set_command(bias + kp * (np.asarray(target) - q) - kd * qd)
        scene.step(1)
        yield


def test_the_arm_swung_into_a_pole_touches_it_and_is_held(bare):
    """Swing towards a pole in the bucket's way (6.5 m from the swing axis, 0.3 rad to the
    right): contacts are counted, the clearance goes to 0 and below, and the kinematic pole
    stops the swing short of its target."""
    scene = bare
    scene.reset()
    _place(scene, (6.5 * math.cos(0.3), -6.5 * math.sin(0.3), 0.3, 4.0))
    start = scene.clearance()
    assert start['machine_obstacle'] > 1.0 and start['obstacle_contacts'] == 0
    q0 = scene.joint_state()[0]
    target = [q0[0] - 0.6, q0[1], q0[2], q0[3]]
    most, least = 0, math.inf
    for _ in _drive(scene, target, 4.0):
        c = scene.clearance()
        most, least = max(most, c['obstacle_contacts']), min(least, c['machine_obstacle'])
        assert c['contacts'] == 0  # none with the truck
    assert most > 0 and least < 0.0
    assert scene.joint_state()[0][0] > target[0] + 0.2, 'the pole did not stop the swing'
    scene.reset()


def test_a_pole_placed_through_the_arm_is_refused_and_nothing_changes(bare):
    """(The contact would throw the arm off its brakes. Contacts with a pole the arm swings
    into are counted: test_the_arm_swung_into_a_pole_touches_it_and_is_held.)"""
    scene = bare
    scene.reset()
    _place(scene, (0.0, -6.0, 0.3, 3.0))
    lip = scene.data.site_xpos[scene.model.site('bucket_tip').id]
    with pytest.raises(ValueError, match='would stand in the arm where it is now'):
        scene.set_obstacles([lip[0]], [lip[1]], [0.3], [lip[2] + 0.5], [0.0], [0.0])
    o = scene.obstacles()
    assert list(o['x']) == [0.0] and list(o['y']) == [-6.0]     # the one before is kept
    assert scene.clearance()['obstacle_contacts'] == 0
    scene.reset()


def test_clearance_matches_a_hand_computation(bare):
    """A pole of radius 0.5 m at (0, 4): the nearest machine geom is the left track (outer face
    at y = 1.15 + 0.3 m, 0 to 0.9 m up), 4 - 0.5 - 1.45 = 2.05 m away; the house (half-width
    1.35 m, 1 to 2.1 m up) is 2.15 m away."""
    scene = bare
    scene.reset()
    assert scene.clearance()['machine_obstacle'] == math.inf  # none placed
    _place(scene, (0.0, 4.0, 0.5, 3.0))
    c = scene.clearance()
    assert c['machine_obstacle'] == pytest.approx(2.05, abs=1e-3)
    assert c['obstacle_contacts'] == 0
    # Beyond the cut-off: distmax, as for the truck.
    _place(scene, (-15.0, -12.0, 0.5, 3.0))
    assert scene.clearance(distmax=5.0)['machine_obstacle'] == pytest.approx(5.0)
    # The pruned search (by bounding spheres) finds the minimum over every pair.
    ring = [(9.5 * math.cos(a), 9.5 * math.sin(a), 0.3, 3.0) for a in np.linspace(-2.8, 0.4, 8)]
    _place(scene, *ring)
    rng = np.random.default_rng(3)
    m, d = scene.model, scene.data
    for _ in range(20):
        d.qpos[scene.qadr] = rng.uniform(np.maximum(scene.lower, -3.0),
                                         np.minimum(scene.upper, 3.0))
        mujoco.mj_kinematics(m, d)
        brute = min(mujoco.mj_geomDistance(m, d, g, o, 5.0, None)
                    for g in scene.machine_geoms for o in scene.obstacle_geoms)
        assert scene.clearance()['machine_obstacle'] == brute
    scene.reset()


@pytest.mark.parametrize('cylinder, words', [
    ((1.0, 0.0, 0.3, 2.0), 'stands over the machine'),
    ((0.0, -3.2, 0.3, 2.0), 'stands over the machine'),  # inside the counterweight's circle
    ((1.0, 6.0, 0.3, 2.0), 'stands over the truck'),
    ((5.3, 6.0, 0.15, 2.0), 'stands over the truck'),  # the chassis to 4.2 m, past the cab
    ((9.0, 0.0, 0.0, 2.0), 'radius 0 m is outside'),
    ((9.0, 0.0, OBSTACLE_RADIUS + 0.5, 2.0), 'radius 3.5 m is outside'),
    ((9.0, 0.0, 0.3, 0.0), 'height 0 m is outside'),
    ((9.0, 0.0, 0.3, 10.5), 'height 10.5 m is outside'),
    ((9.0, 0.0, 0.3, 2.0, 4.0, 4.0), 'speed 5.66 m/s is over 5 m/s'),
    ((9.0, math.nan, 0.3, 2.0), 'must be finite'),
])
def test_refusals_say_which_cylinder_and_why_and_change_nothing(bare, cylinder, words):
    scene = bare
    scene.reset()
    _place(scene, (-8.0, 0.0, 0.3, 1.8))
    before = scene.obstacles()
    with pytest.raises(ValueError, match=words) as err:
        _place(scene, (12.0, 0.0, 0.3, 1.8), cylinder)
    assert str(err.value).startswith('cylinder 1')
    after = scene.obstacles()
    assert all(np.array_equal(before[k], after[k]) for k in before)
    scene.reset()


def test_refusals_of_the_request_as_a_whole(bare):
    scene = bare
    scene.reset()
    with pytest.raises(ValueError, match='same length'):
        scene.set_obstacles([9.0], [0.0], [0.3], [2.0], [0.0], [])
    with pytest.raises(ValueError, match='9 cylinders asked for.*8 obstacle slots'):
        _place(scene, *[(9.0 + i, 0.0, 0.3, 2.0) for i in range(9)])
    # The truck's footprint where it glides to counts too.
    scene.move_truck(3.0, 6.0, 0.0, duration=1.0)  # the chassis' front from 5.2 m to 7.2 m
    with pytest.raises(ValueError, match='where it is gliding to'):
        _place(scene, (6.6, 6.0, 0.3, 2.0))
    assert not len(scene.obstacles()['id'])
    scene.reset()


def test_reset_removes_the_obstacles(bare):
    scene = bare
    _place(scene, (9.0, 0.0, 0.3, 2.0, 1.0, 0.0), (-9.0, 0.0, 0.3, 2.0))
    scene.step(10)
    scene.reset()
    assert not len(scene.obstacles()['id'])
    assert all(scene.model.geom_contype[g] == 0 for g in scene.obstacle_geoms)
    assert all(scene.data.geom_xpos[g][2] < -10.0 for g in scene.obstacle_geoms)
    assert scene.clearance()['machine_obstacle'] == math.inf
    assert scene.time == 0.0
    # Empty arrays remove them too.
    _place(scene, (9.0, 0.0, 0.3, 2.0))
    _place(scene)
    assert not len(scene.obstacles()['id'])


def _loaded_bed():
    """A scene with its 100 particles at rest in the truck's bed (none in the bucket)."""
    scene = Scene(SceneConfig(fill=False))
    x, y, _ = scene.truck_pose()
    r = scene.config.particle_radius
    step = 2.05 * r
    grid = [(px, py, 1.45 + r + 0.01 + k * step) for k in range(3)
            for px in np.arange(-1.2, 1.2, step) for py in np.arange(-0.9, 0.9, step)]
    for i, adr in enumerate(scene.particle_qadr):
        scene.data.qpos[adr:adr + 3] = np.array(grid[i]) + [x, y, 0.0]
    scene.data.qvel[:] = 0.0
    mujoco.mj_forward(scene.model, scene.data)
    scene.step(int(1.0 / DT))
    assert scene.payload_status()['in_truck'] == scene.config.n_particles
    return scene


def _in_truck_frame(scene):
    x, y, yaw = scene.truck_pose()
    c, s = math.cos(yaw), math.sin(yaw)
    p = scene.particle_positions()
    dx, dy = p[:, 0] - x, p[:, 1] - y
    return np.stack([c * dx + s * dy, -s * dx + c * dy, p[:, 2]], 1)


def test_the_truck_glides_smoothly_with_its_load():
    """1 m along and 0.3 rad round in 1 s of sim time: the pose follows the quintic
    smoothstep, from rest to rest, arrives at t0 + truck_move_time and not before, and the load
    rides along: still in the bed, within millimetres of where it lay in it."""
    scene = _loaded_bed()
    assert scene.config.truck_move_time == 1.0
    x0, y0, yaw0 = scene.truck_pose()
    load = _in_truck_frame(scene)
    message = scene.move_truck(x0 + 1.0, y0, yaw0 + 0.3)
    assert 'moving' in message and 'over 1.00 s' in message
    t0 = scene.time
    times, poses = [], []
    while scene.truck_moving:
        scene.step(1)
        assert not scene.asleep
        times.append(scene.time - t0)
        poses.append(scene.truck_pose())
        assert len(times) < 2000, 'the glide did not end'
    times, poses = np.array(times), np.array(poses)
    # Arrives after truck_move_time of sim time (the step at or after it), at the pose.
    assert times[-1] == pytest.approx(1.0, abs=DT / 2)
    assert poses[-1] == pytest.approx([x0 + 1.0, y0, yaw0 + 0.3], abs=1e-12)
    assert np.all(np.abs(poses[:-1, 0] - (x0 + 1.0)) > 1e-9)
    s = np.array([smoothstep5(t)[0] for t in times])
    assert poses[:, 0] == pytest.approx(x0 + s, abs=1e-12)
    assert poses[:, 2] == pytest.approx(yaw0 + 0.3 * s, abs=1e-12)
    # Smooth: the speed rises from 0 to 15/8 m/s at half time and falls back to 0, the
    # acceleration stays within the smoothstep's 10 / sqrt(3) m/s^2, and it changes by at most
    # its jerk (60 m/s^3 at the ends) a step: no jump.
    speed = np.diff(poses[:, 0]) / DT
    accel = np.diff(speed) / DT
    assert speed[0] < 0.01 and speed[-1] < 0.01
    assert speed.max() == pytest.approx(15.0 / 8.0, rel=0.01)
    assert np.abs(accel).max() < 10.0 / math.sqrt(3.0) * 1.01
    assert np.abs(np.diff(accel)).max() < 60.0 * DT * 1.01
    counts = scene.payload_status()
    assert counts['in_truck'] == scene.config.n_particles, counts
    assert np.abs(_in_truck_frame(scene) - load).max() < 0.01
    # At rest again, the site can sleep (once the load has settled from the stop).
    scene.step(int(1.0 / DT))
    assert scene.asleep


def test_a_move_over_the_machine_or_with_no_move_time_is_at_once_and_reset_puts_it_back(bare):
    scene = bare
    scene.reset()
    # From the left (y = 6) to the right (y = -6): the straight path crosses the machine.
    message = scene.move_truck(1.0, -6.0, 0.0)
    assert 'at once' in message and 'over the machine' in message
    assert not scene.truck_moving and scene.truck_pose()[:2] == pytest.approx((1.0, -6.0))
    message = scene.move_truck(1.5, -6.0, 0.0, duration=0.0)
    assert 'at once' in message and scene.truck_pose()[0] == pytest.approx(1.5)
    # A move while gliding starts a new glide from where the truck is; reset ends it at once.
    scene.move_truck(2.5, -6.0, 0.0)
    scene.step(250)
    halfway = scene.truck_pose()
    assert halfway[0] == pytest.approx(2.0, abs=1e-9)
    scene.move_truck(1.5, -6.0, 0.0)
    scene.step(1)
    assert scene.truck_pose()[0] == pytest.approx(2.0, abs=1e-4)
    scene.reset()
    assert not scene.truck_moving
    assert scene.truck_pose() == pytest.approx(scene.config.truck_pose)
    scene.step(600)
    assert scene.truck_pose() == pytest.approx(scene.config.truck_pose)
    with pytest.raises(ValueError, match='overlap'):
        scene.move_truck(1.0, 1.0, 0.0)
