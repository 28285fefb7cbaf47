"""Obstacles and the gliding truck in the simulator as a user starts it: scripts/start_sim.sh.

One simulator (physics with the lasers, and stereo) runs for the whole module on a domain of its
own; this process places cylinders through /mujoco_sim/set_obstacles and through the user's
scripts/set_obstacles.sh, and checks what comes out on the wire: the answers, /sim/obstacles,
/sim/clearance's machine_obstacle, a scan and a stereo image that see the pole, and a truck that
glides when /mujoco_sim/set_truck_pose moves it. Every wait is on something observable, in sim
time; the wall-time bounds only end a hung test.
"""
import contextlib
import math
import signal
import subprocess

from excavator_common.timeutil import stamp_s
from excavator_interfaces.msg import Clearance, Obstacles
from excavator_interfaces.srv import SetObstacles, SetTruckPose
from excavator_sim.scene import Scene, SceneConfig
from geometry_msgs.msg import PoseStamped
from graph import fresh_domain, Listener, ROOT, ros_env, Script
import mujoco
import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, JointState, LaserScan
from std_srvs.srv import Trigger

RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
SENSOR_DEEP = QoSProfile(depth=200, reliability=ReliabilityPolicy.BEST_EFFORT)
TRUCK = (1.0, 6.0, 0.0)
POLE = (8.0, 3.0, 0.3, 3.0)                 # x, y, radius, height: ahead, in the cameras' view
WALKER = (-8.0, -8.0, 0.3, 1.8, 1.4, 0.0)   # behind the machine, walking along x


@pytest.fixture(scope='module')
def sim(tmp_path_factory):
    domain = fresh_domain()
    env = ros_env(domain)
    log = tmp_path_factory.mktemp('sim_obstacles') / 'start_sim.log'
    script = Script(['start_sim.sh', '-p', f'truck_pose:=[{TRUCK[0]}, {TRUCK[1]}, {TRUCK[2]}]'],
                    env, log)
    listener = Listener('sim_obstacles_test', domain)
    listener.record(Clock, '/clock', RELIABLE, keep=200, time_base=True)
    listener.record(JointState, '/joint_states', RELIABLE, keep=200)
    listener.record(LaserScan, '/scan/upper', SENSOR_DEEP, keep=100)
    listener.record(Obstacles, '/sim/obstacles', RELIABLE, keep=200, time_base=True)
    listener.record(Clearance, '/sim/clearance', RELIABLE, keep=400, time_base=True)
    listener.record(PoseStamped, '/sim/truck_pose', RELIABLE, keep=400, time_base=True)
    try:
        listener.wait_for(lambda: listener.get('/sim/obstacles') and listener.get('/scan/upper'),
                          90.0, 'the simulator (is it starting?)\n' + script.output()[-3000:])
        yield script, listener, env, domain
    finally:
        listener.close()
        rc = script.stop(signal.SIGTERM)
        assert rc in (0, 143), f'start_sim.sh ended with {rc}:\n{script.output()[-3000:]}'


def _set(listener, *cylinders):
    req = SetObstacles.Request()
    rows = [tuple(c) + (0.0, 0.0)[:6 - len(c)] for c in cylinders]
    cols = list(zip(*rows)) if rows else [()] * 6
    req.x, req.y, req.radius, req.height, req.vx, req.vy = (list(c) for c in cols)
    return listener.call(SetObstacles, '/mujoco_sim/set_obstacles', req)


def _after(listener, topic: str, t: float) -> list:
    return [m for m in listener.get(topic) if stamp_s(m.header.stamp) > t]


def _wait_after(listener, topic: str, t: float, n: int = 1, what: str = '') -> list:
    """Wait for n messages of a topic stamped after sim time t; return them all."""
    listener.wait_for(lambda: len(_after(listener, topic, t)) >= n, 60.0,
                      f'{n} {topic} after t = {t:.2f} s {what}')
    return _after(listener, topic, t)


def _model_at(joints: JointState) -> Scene:
    """A scene of this process with the machine's joints as on the wire (no payload)."""
    scene = Scene(SceneConfig(n_particles=0, settle_time=0.0))
    scene.data.qpos[scene.qadr] = joints.position
    mujoco.mj_kinematics(scene.model, scene.data)
    return scene


@contextlib.contextmanager
def _images(domain: int):
    """The left images, on a listener of their own (as in test_sim_graph.py: they are big)."""
    images = Listener('sim_obstacles_images', domain)
    try:
        images.record(Image, '/stereo/left/image_raw', SENSOR_DEEP, keep=4)
        yield images
    finally:
        images.close()


def _green(image: Image) -> int:
    px = np.frombuffer(bytes(image.data), np.uint8).reshape(image.height, image.width, 3)
    px = px.astype(int)
    return int(((px[:, :, 1] > 120) & (px[:, :, 1] > 1.3 * px[:, :, 0])
                & (px[:, :, 1] > 2 * px[:, :, 2])).sum())


def test_placed_obstacles_are_on_the_wire_in_the_scans_the_images_and_the_clearance(sim):
    _, listener, _, domain = sim
    t0 = listener.sim_now()
    answer = _set(listener, POLE, WALKER)
    assert answer.success, answer.message
    assert answer.message.startswith('placed 2 cylinders') and 'moving at (1.40, 0.00) m/s' \
        in answer.message
    # /sim/obstacles: the ground truth, slot ids, every height known; the walker walks.

    def placed():
        return [m for m in _after(listener, '/sim/obstacles', t0) if len(m.id) == 2]
    listener.wait_for(lambda: len(placed()) >= 2, 60.0, 'two /sim/obstacles with both placed')
    msgs = placed()
    first, last = msgs[0], msgs[-1]
    assert first.header.frame_id == 'base_link'
    assert list(first.id) == [0, 1] and list(first.height_measured) == [True, True]
    assert (first.x[0], first.y[0], first.radius[0], first.height[0]) == pytest.approx(POLE)
    assert (first.radius[1], first.height[1], first.vx[1], first.vy[1]) == \
        pytest.approx(WALKER[2:])
    dt = stamp_s(last.header.stamp) - stamp_s(first.header.stamp)
    assert dt > 0.05
    assert (last.x[1] - first.x[1]) / dt == pytest.approx(1.4, rel=1e-6)
    assert last.y[1] == first.y[1] == WALKER[1] and last.x[0] == POLE[0]
    # /sim/clearance: the machine to the nearest obstacle, as this process computes it.
    stamp = stamp_s(first.header.stamp)
    clearance = _wait_after(listener, '/sim/clearance', stamp)[0]
    scene = _model_at(listener.get('/joint_states')[-1])
    scene.set_obstacles(*[[c] for c in POLE], [0.0], [0.0])
    expected = scene.clearance()['machine_obstacle']
    assert 0.5 < expected < 5.0
    assert clearance.machine_obstacle == pytest.approx(expected, abs=1e-3)
    assert clearance.machine_obstacle_contacts == 0
    # /scan/upper (2.4 m up; the pole is 3 m tall): the range at the pole's bearing is its
    # distance from the laser less its radius, within the 1 cm noise.
    scan = _wait_after(listener, '/scan/upper', stamp)[-1]
    site = scene.model.site('laser_upper').id
    origin, rot = scene.data.site_xpos[site][:2], scene.data.site_xmat[site].reshape(3, 3)
    to_pole = np.array(POLE[:2]) - origin
    bearing = math.atan2(to_pole @ rot[:2, 1], to_pole @ rot[:2, 0])
    i = int(round((bearing - scan.angle_min) / scan.angle_increment))
    assert scan.ranges[i] == pytest.approx(np.linalg.norm(to_pole) - POLE[2], abs=0.05)
    # The stereo process renders it from the state the physics sends.
    with _images(domain) as images:
        images.wait_for(lambda: [m for m in images.get('/stereo/left/image_raw')
                                 if stamp_s(m.header.stamp) > stamp], 120.0,
                        'a left image after the pole was placed')
        image = images.get('/stereo/left/image_raw')[-1]
    assert _green(image) > 1000


@pytest.mark.parametrize('cylinder, words', [
    ((1.0, 0.0, 0.3, 2.0), 'cylinder 1 at (1.00, 0.00) m with radius 0.30 m stands over the '
     'machine'),
    ((TRUCK[0], TRUCK[1], 0.3, 2.0), 'cylinder 1 at (1.00, 6.00) m with radius 0.30 m stands '
     'over the truck'),
    ((12.0, 0.0, 4.0, 2.0), 'cylinder 1 at (12.00, 0.00) m: radius 4 m is outside (0, 3] m'),
    ((12.0, 0.0, 0.3, 2.0, 6.0, 0.0), 'speed 6.00 m/s is over 5 m/s'),
])
def test_refusals_say_why_and_change_nothing(sim, cylinder, words):
    _, listener, _, _ = sim
    assert _set(listener, POLE).success
    answer = _set(listener, (-10.0, 0.0, 0.3, 2.0), cylinder)
    assert not answer.success
    assert words in answer.message and answer.message.endswith('nothing was changed')
    t = listener.sim_now()
    last = _wait_after(listener, '/sim/obstacles', t)[-1]
    assert list(last.id) == [0] and last.x[0] == POLE[0]


def test_arrays_of_different_lengths_are_refused(sim):
    _, listener, _, _ = sim
    req = SetObstacles.Request(x=[9.0], y=[0.0], radius=[0.3], height=[2.0], vx=[0.0], vy=[])
    answer = listener.call(SetObstacles, '/mujoco_sim/set_obstacles', req)
    assert not answer.success and 'same length' in answer.message


def _script(env, *args):
    out = subprocess.run([str(ROOT / 'scripts' / 'set_obstacles.sh')] + list(args), env=env,
                         capture_output=True, text=True, timeout=120)
    return out.returncode, out.stdout + out.stderr


def test_the_users_script(sim):
    _, listener, env, _ = sim
    rc, out = _script(env, '8', '3', '0.3', '3,', '-8', '-8', '0.3', '1.8', '1.4', '0')
    assert rc == 0 and out.startswith('OK: placed 2 cylinders'), out
    t = listener.sim_now()
    assert len(_wait_after(listener, '/sim/obstacles', t)[-1].id) == 2
    rc, out = _script(env, '1', '0', '0.3', '2')
    assert rc == 1 and out.startswith('REFUSED: cylinder 0 at (1.00, 0.00) m') and \
        'stands over the machine' in out, out
    rc, out = _script(env, '1', '0', '0.3')
    assert rc == 2 and '3 numbers' in out, out
    rc, out = _script(env, '--clear')
    assert rc == 0 and 'every obstacle removed' in out, out
    t = listener.sim_now()
    assert not len(_wait_after(listener, '/sim/obstacles', t)[-1].id)
    clearance = _wait_after(listener, '/sim/clearance', t)[-1]
    assert clearance.machine_obstacle == math.inf and clearance.machine_obstacle_contacts == 0


def _after_reset(listener, topic: str, before: float) -> list:
    """Messages of the new time base: stamped below the sim time the reset came at."""
    return [m for m in listener.get(topic) if stamp_s(m.header.stamp) < before - 1.0]


def test_reset_removes_the_obstacles(sim):
    _, listener, _, _ = sim
    assert _set(listener, POLE).success
    listener.wait_sim(max(listener.sim_now(), 3.0), 'a time base to tell from the reset')
    before = listener.sim_now()
    listener.clear()
    assert listener.call(Trigger, '/mujoco_sim/reset', Trigger.Request()).success
    listener.wait_for(lambda: _after_reset(listener, '/sim/obstacles', before)
                      and _after_reset(listener, '/sim/clearance', before), 60.0,
                      '/sim/obstacles and /sim/clearance after the reset')
    assert not len(_after_reset(listener, '/sim/obstacles', before)[-1].id)
    assert _after_reset(listener, '/sim/clearance', before)[-1].machine_obstacle == math.inf


def _xyyaw(msg: PoseStamped):
    o = msg.pose.orientation
    return msg.pose.position.x, msg.pose.position.y, 2.0 * math.atan2(o.z, o.w)


def test_set_truck_pose_glides_and_reset_puts_it_back_at_once(sim):
    _, listener, _, _ = sim
    target = (2.0, 6.0, 0.2)
    t0 = listener.sim_now()
    _wait_after(listener, '/sim/truck_pose', t0, what='(the truck at rest before the move)')
    req = SetTruckPose.Request()
    req.pose.position.x, req.pose.position.y = target[:2]
    req.pose.orientation.w, req.pose.orientation.z = math.cos(0.1), math.sin(0.1)
    answer = listener.call(SetTruckPose, '/mujoco_sim/set_truck_pose', req)
    assert answer.success and 'moving' in answer.message and 'over 1.00 s' in answer.message, \
        answer.message

    def arrived():
        return [m for m in _after(listener, '/sim/truck_pose', t0)
                if _xyyaw(m) == pytest.approx(target, abs=1e-9)]
    listener.wait_for(arrived, 60.0, 'the truck at its new pose on /sim/truck_pose')
    msgs = _after(listener, '/sim/truck_pose', t0)
    poses = np.array([_xyyaw(m) for m in msgs])
    stamps = np.array([stamp_s(m.header.stamp) for m in msgs])
    between = (poses[:, 0] > TRUCK[0] + 1e-6) & (poses[:, 0] < target[0] - 1e-6)
    # At 10 Hz over 1 s: about 9 poses on the way, in order, the yaw turning with x.
    assert between.sum() >= 7, poses
    assert np.all(np.diff(poses[:, 0]) >= 0.0) and np.all(np.diff(poses[:, 2]) >= 0.0)
    assert poses[between, 2] == pytest.approx(
        0.2 * (poses[between, 0] - TRUCK[0]) / (target[0] - TRUCK[0]), abs=1e-9)
    assert poses[between, 1] == pytest.approx(TRUCK[1])
    # It took truck_move_time (1 s): from the last pose at the start to the first at the
    # target, 1 s give or take a 0.1 s sample.
    left = stamps[poses[:, 0] <= TRUCK[0] + 1e-6]
    came = stamps[poses[:, 0] >= target[0] - 1e-6]
    assert len(left) and 0.85 <= came.min() - left.max() <= 1.15, (left, came)
    # Reset: at once, back at the starting pose.
    listener.wait_sim(max(listener.sim_now() + 0.2, 3.0), 'a time base to tell from the reset')
    before = listener.sim_now()
    listener.clear()
    assert listener.call(Trigger, '/mujoco_sim/reset', Trigger.Request()).success
    listener.wait_for(lambda: _after_reset(listener, '/sim/truck_pose', before), 60.0,
                      '/sim/truck_pose after the reset')
    for m in _after_reset(listener, '/sim/truck_pose', before):
        assert _xyyaw(m) == pytest.approx(TRUCK, abs=1e-9)
