"""The simulator as a user starts it: scripts/start_sim.sh, separate processes, real DDS.

One simulator runs for the whole module (real-time factor 1, so that the stereo rate is the one a
user gets); this pytest process listens from outside. Rates are measured in sim time.
"""
import contextlib
import math
import os
from pathlib import Path
import signal
import time

from excavator_common.images import decode
from excavator_common.timeutil import stamp_s
from excavator_interfaces.msg import Clearance, PayloadStatus
from excavator_interfaces.srv import SetTruckPose
from excavator_sim.scene import Scene, SceneConfig
from excavator_sim.sensors import StereoRig
from geometry_msgs.msg import PoseStamped
from graph import fresh_domain, Listener, ros_env, Script
import mujoco
import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, JointState, LaserScan
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Best effort as the sensors publish, with a deep queue: this process keeps every message that
# reaches it, so that rates are the simulator's, not how quickly this process takes them.
SENSOR_DEEP = QoSProfile(depth=200, reliability=ReliabilityPolicy.BEST_EFFORT)
TRUCK = (1.0, 6.0, 0.0)


@pytest.fixture(scope='module')
def sim(tmp_path_factory):
    domain = fresh_domain()
    env = ros_env(domain)
    log = tmp_path_factory.mktemp('sim') / 'start_sim.log'
    script = Script(['start_sim.sh', '-p', f'truck_pose:=[{TRUCK[0]}, {TRUCK[1]}, {TRUCK[2]}]'],
                    env, log)
    listener = Listener('sim_test', domain)
    listener.record(Clock, '/clock', RELIABLE, keep=2000)
    listener.record(JointState, '/joint_states', RELIABLE, keep=4000)
    listener.record(LaserScan, '/scan/upper', SENSOR_DEEP, keep=800)
    listener.record(LaserScan, '/scan/lower', SENSOR_DEEP, keep=800)
    listener.record(CameraInfo, '/stereo/left/camera_info', SENSOR_DEEP, keep=200)
    listener.record(CameraInfo, '/stereo/right/camera_info', SENSOR_DEEP, keep=200)
    listener.record(PoseStamped, '/sim/truck_pose', LATCHED, keep=50)
    listener.record(PayloadStatus, '/sim/payload', RELIABLE, keep=50)
    listener.record(Clearance, '/sim/clearance', RELIABLE, keep=400)
    try:
        listener.wait_for(lambda: len(listener.get('/stereo/right/camera_info')) > 0, 90.0,
                          'the first stereo pair (is the simulator starting?)\n'
                          + script.output()[-3000:])
        yield script, listener, domain
    finally:
        listener.close()
        rc = script.stop(signal.SIGTERM)
        assert rc in (0, 143), f'start_sim.sh ended with {rc}:\n{script.output()[-3000:]}'


def _listen(listener, seconds: float) -> float:
    """Clear the buffers, then wait for `seconds` of sim time; return the start time."""
    listener.clear()
    # A hang guard: on a busy machine sim time waits for each stereo render (stereo_sync).
    listener.wait_for(lambda: len(listener.get('/clock')) > 0, 60.0, '/clock')
    start = listener.sim_now()
    listener.wait_sim(start + seconds, f'{seconds} s of sim time')
    return start


@contextlib.contextmanager
def _images(domain: int):
    """A listener of its own that records the stereo images, for as long as a test needs them:
    2 x 900 kB at 10 Hz overflow a process's socket buffers on a busy machine, and camera_info,
    sent the same way, would be lost with them (best effort), so rates are measured without
    them. (A listener closed, not a subscription destroyed while its executor spins.)"""
    images = Listener('sim_test_images', domain)
    try:
        for side in ('left', 'right'):
            images.record(Image, f'/stereo/{side}/image_raw', SENSOR_DEEP, keep=4)
        yield images
    finally:
        images.close()


def _rate(msgs, stamp_of) -> float:
    stamps = sorted(stamp_of(m) for m in msgs)
    assert len(stamps) >= 3, f'only {len(stamps)} messages'
    return (len(stamps) - 1) / (stamps[-1] - stamps[0])


def test_topics_types_frames_and_rates(sim):
    _, listener, domain = sim
    _listen(listener, 6.0)
    header = (lambda m: stamp_s(m.header.stamp))
    assert _rate(listener.get('/clock'), lambda m: stamp_s(m.clock)) == pytest.approx(100, 0.02)
    joints = listener.get('/joint_states')
    assert _rate(joints, header) >= 99.0
    assert list(joints[-1].name) == ['swing_joint', 'boom_joint', 'stick_joint', 'bucket_joint']
    assert len(joints[-1].position) == len(joints[-1].velocity) == len(joints[-1].effort) == 4
    for name in ('upper', 'lower'):
        scans = listener.get(f'/scan/{name}')
        assert _rate(scans, header) == pytest.approx(40.0, rel=0.03)
        assert scans[-1].header.frame_id == f'laser_{name}'
        assert len(scans[-1].ranges) == 1081
        assert scans[-1].angle_increment == pytest.approx(math.radians(0.25))
    for side in ('left', 'right'):
        infos = listener.get(f'/stereo/{side}/camera_info')
        rate = _rate(infos, header)
        # Every render state is rendered: sim time waits for the stereo process (stereo_sync).
        assert rate == pytest.approx(10.0, rel=0.02), f'{side} stereo at {rate:.2f} Hz'
        assert infos[-1].header.frame_id == f'stereo_{side}_optical'
    with _images(domain) as images:
        for side in ('left', 'right'):
            images.wait_for(lambda: images.get(f'/stereo/{side}/image_raw'), 120.0,
                            f'a {side} image')
            image = images.get(f'/stereo/{side}/image_raw')[-1]
            assert (image.width, image.height, image.encoding) == (640, 480, 'rgb8')
            assert len(image.data) == 640 * 480 * 3
    truck = listener.get('/sim/truck_pose')[-1]
    assert truck.header.frame_id == 'base_link'
    assert (truck.pose.position.x, truck.pose.position.y) == pytest.approx(TRUCK[:2])
    assert _rate(listener.get('/sim/payload'), header) == pytest.approx(10.0, rel=0.05)
    clearance = listener.get('/sim/clearance')
    assert _rate(clearance, header) == pytest.approx(50.0, rel=0.03)
    assert 3.0 < clearance[-1].bucket_truck < 5.0 and clearance[-1].machine_truck_contacts == 0


def test_compressed_images_are_the_raw_pixels_png_coded(sim):
    """image_raw/compressed (image_transport's names), coded while someone subscribes: PNG,
    lossless, so the pair decodes to the raw images of the same stamp."""
    _, _, domain = sim
    with _images(domain) as images:
        for side in ('left', 'right'):
            images.record(CompressedImage, f'/stereo/{side}/image_raw/compressed', SENSOR_DEEP,
                          keep=4)

        def same_stamp(side):
            raw = {stamp_s(m.header.stamp): m for m in images.get(f'/stereo/{side}/image_raw')}
            for c in images.get(f'/stereo/{side}/image_raw/compressed'):
                if stamp_s(c.header.stamp) in raw:
                    return raw[stamp_s(c.header.stamp)], c
            return None
        for side in ('left', 'right'):
            images.wait_for(lambda: same_stamp(side), 120.0,
                            f'a {side} compressed image and the raw one of its stamp')
            raw, comp = same_stamp(side)
            assert comp.format == 'rgb8; png compressed bgr8'
            assert comp.header.frame_id == raw.header.frame_id == f'stereo_{side}_optical'
            assert len(comp.data) < len(raw.data) / 2
            rgb, why = decode(comp.format, comp.data)
            assert why == 'ok'
            assert np.array_equal(rgb.reshape(-1), np.frombuffer(bytes(raw.data), np.uint8))


def test_stamps_are_sim_time_and_consistent(sim):
    _, listener, _ = sim
    _listen(listener, 1.0)
    now = listener.sim_now()
    for topic in ('/joint_states', '/scan/upper', '/stereo/left/camera_info'):
        last = stamp_s(listener.get(topic)[-1].header.stamp)
        assert now - 1.0 < last <= now + 0.05, topic


def test_camera_info_is_consistent(sim):
    _, listener, _ = sim
    left = listener.get('/stereo/left/camera_info')[-1]
    right = listener.get('/stereo/right/camera_info')[-1]
    assert list(left.k) == list(right.k)
    fx = left.k[0]
    assert left.p[3] == 0.0
    baseline = -right.p[3] / fx
    assert baseline == pytest.approx(0.5, abs=1e-6)
    assert (left.width, left.height) == (640, 480)


def _laser_points_world(scan: LaserScan, site_pos, site_rot) -> np.ndarray:
    r = np.asarray(scan.ranges, dtype=float)
    a = scan.angle_min + np.arange(len(r)) * scan.angle_increment
    ok = np.isfinite(r)
    local = np.stack([r[ok] * np.cos(a[ok]), r[ok] * np.sin(a[ok]), np.zeros(ok.sum())], 1)
    return site_pos + local @ site_rot.T


def test_laser_ranges_agree_with_the_true_truck_pose(sim):
    """Echoes on the truck lie on its outer wall facing the machine, within the 1 cm noise."""
    _, listener, _ = sim
    joints = listener.get('/joint_states')[-1]
    truth = listener.get('/sim/truck_pose')[-1].pose
    yaw = 2 * math.atan2(truth.orientation.z, truth.orientation.w)
    model = Scene(SceneConfig(n_particles=0, settle_time=0.0))
    model.data.qpos[model.qadr] = joints.position
    mujoco.mj_kinematics(model.model, model.data)
    site = model.model.site('laser_upper').id
    pts = _laser_points_world(listener.get('/scan/upper')[-1], model.data.site_xpos[site],
                              model.data.site_xmat[site].reshape(3, 3))
    c, s = math.cos(yaw), math.sin(yaw)
    d = pts[:, :2] - [truth.position.x, truth.position.y]
    local = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], 1)
    on_wall = (np.abs(local[:, 0]) < 2.5) & (np.abs(local[:, 1] + 1.2) < 0.2)
    assert on_wall.sum() > 50
    err = local[on_wall, 1] + 1.2
    assert abs(err.mean()) < 0.005
    assert 0.005 < err.std() < 0.02  # the default 1 cm Gaussian noise is there


def _red_near_corner(image: Image):
    """Pixel (u, v) of the red bed's leftmost column, at its top: the near front top corner."""
    px = np.frombuffer(bytes(image.data), np.uint8).reshape(image.height, image.width, 3)
    px = px.astype(int)
    red = (px[:, :, 0] > 100) & (px[:, :, 0] > 2 * px[:, :, 1]) & (px[:, :, 0] > 2 * px[:, :, 2])
    columns = np.nonzero(red.sum(axis=0) >= 3)[0]
    assert len(columns) > 20, 'the truck is not in view'
    u = columns[0]
    v = np.nonzero(red[:, u])[0][0]
    return float(u), float(v)


def test_stereo_triangulates_a_truck_corner_where_the_truck_is(sim):
    """Put the truck ahead of the cameras, turned 90 deg; triangulate its near top corner."""
    _, listener, domain = sim
    request = SetTruckPose.Request()
    request.pose.position.x = 10.0
    request.pose.orientation.w, request.pose.orientation.z = math.cos(math.pi / 4), \
        math.sin(math.pi / 4)
    answer = listener.call(SetTruckPose, '/mujoco_sim/set_truck_pose', request)
    assert answer.success, answer.message
    start = listener.sim_now()

    def pair():
        lefts = images.get('/stereo/left/image_raw')
        rights = {stamp_s(m.header.stamp): m for m in images.get('/stereo/right/image_raw')}
        for left in reversed(lefts):
            t = stamp_s(left.header.stamp)
            if t > start + 0.2 and t in rights:
                return left, rights[t]
        return None
    with _images(domain) as images:
        images.wait_for(lambda: pair() is not None, 120.0, 'a stereo pair with the moved truck')
        left, right = pair()
    info_l = listener.get('/stereo/left/camera_info')[-1]
    info_r = listener.get('/stereo/right/camera_info')[-1]
    fx, fy, cx, cy = info_l.k[0], info_l.k[4], info_l.k[2], info_l.k[5]
    baseline = -info_r.p[3] / fx
    (ul, vl), (ur, vr) = _red_near_corner(left), _red_near_corner(right)
    assert abs(vl - vr) <= 2.0, 'the images are not rectified'
    depth = fx * baseline / (ul - ur)
    optical = np.array([(ul - cx) * depth / fx, (vl - cy) * depth / fy, depth])
    joints = listener.get('/joint_states')[-1]
    model = Scene(SceneConfig(n_particles=0, settle_time=0.0))
    model.data.qpos[model.qadr] = joints.position
    mujoco.mj_kinematics(model.model, model.data)
    rig = StereoRig(model.model, 64, 48)
    cam_pos, cam_rot = rig.camera_pose(model.data, 'left')
    rig.close()
    world = cam_pos + cam_rot @ optical
    # Truck frame (x_t, y_t) -> world (10 - y_t, x_t) at yaw 90 deg. The near front top corner:
    # front wall x_t = 2.65, near side y_t = 1.2, wall top z = 2.5.
    expected = np.array([10.0 - 1.2, 2.65, 2.5])
    # One pixel of disparity is about 5 % of the depth at 7.7 m: 0.4 m.
    assert np.linalg.norm(world - expected) < 0.5, (world, expected)
    answer = listener.call(Trigger, '/mujoco_sim/reset', Trigger.Request())
    assert answer.success


def test_no_commands_hold_the_pose(sim):
    """No effort commands: the brakes hold, the pivot drifts < 1 cm in 10 s of sim time."""
    _, listener, _ = sim
    listener.call(Trigger, '/mujoco_sim/reset', Trigger.Request())
    _listen(listener, 0.5)
    model = Scene(SceneConfig(n_particles=0, settle_time=0.0))

    def pivot(js):
        model.data.qpos[model.qadr] = js.position
        mujoco.mj_kinematics(model.model, model.data)
        return model.bucket_pivot()
    first = pivot(listener.get('/joint_states')[-1])
    _listen(listener, 10.0)
    last = pivot(listener.get('/joint_states')[-1])
    assert np.linalg.norm(last - first) < 0.01
    payload = listener.get('/sim/payload')[-1]
    assert payload.in_bucket == payload.total >= 100


def test_bad_commands_are_refused_and_the_sim_keeps_running(sim):
    script, listener, _ = sim
    pub = listener.node.create_publisher(Float64MultiArray, '/effort_controller/commands',
                                         RELIABLE)
    listener.wait_for(lambda: pub.get_subscription_count() > 0, 10.0, 'the command subscriber')
    before = np.array(listener.get('/joint_states')[-1].position)
    for data in ([1.0, 2.0, 3.0], [math.nan, 0.0, 0.0, 0.0]):
        pub.publish(Float64MultiArray(data=data))
    _listen(listener, 1.0)
    after = np.array(listener.get('/joint_states')[-1].position)
    assert np.abs(after - before).max() < 1e-4, 'a refused command moved the arm'
    log = script.output()
    assert 'expected 4 efforts' in log and 'got 3' in log
    assert 'efforts must be finite' in log
    listener.node.destroy_publisher(pub)


@pytest.mark.parametrize('x, y, z, words', [
    (40.0, 0.0, 0.0, 'arena'),
    (1.0, 1.0, 0.0, 'overlap'),
    (1.0, 6.0, 0.5, 'ground'),
])
def test_truck_poses_out_of_the_arena_are_refused(sim, x, y, z, words):
    _, listener, _ = sim
    request = SetTruckPose.Request()
    request.pose.position.x, request.pose.position.y, request.pose.position.z = x, y, z
    request.pose.orientation.w = 1.0
    answer = listener.call(SetTruckPose, '/mujoco_sim/set_truck_pose', request)
    assert not answer.success
    assert words in answer.message
    _listen(listener, 0.3)
    truth = listener.get('/sim/truck_pose')[-1].pose.position
    assert (truth.x, truth.y) == pytest.approx(TRUCK[:2])


def _child(script: Script, name: str) -> int:
    """The pid of the script's child process whose command line holds `name` (from /proc)."""
    pids = []
    for entry in Path('/proc').iterdir():
        try:
            ppid = int((entry / 'stat').read_text().rsplit(')', 1)[1].split()[1])
            cmdline = (entry / 'cmdline').read_bytes().replace(b'\0', b' ').decode()
        except (OSError, ValueError, IndexError):
            continue
        if ppid == script.proc.pid and name in cmdline:
            pids.append(int(entry.name))
    assert len(pids) == 1, f'{name} among the children of start_sim.sh: {pids}'
    return pids[0]


def test_sim_time_waits_for_a_stalled_stereo_process_and_goes_on_with_it(sim):
    """stereo_sync is a lockstep: while the stereo process is in the graph, sim time waits for
    its render however long it takes. Here the renderer is stopped (SIGSTOP) for 4 s of wall
    time, twice the 2 s after which the physics used to go on without it."""
    script, listener, _ = sim
    stereo = _child(script, 'stereo_node')
    listener.wait_sim(listener.sim_now() + 0.5, 'the stereo running')
    os.kill(stereo, signal.SIGSTOP)
    try:
        stopped = listener.sim_now()
        time.sleep(4.0)  # the wall time that the physics must wait through: what is tested
        held = listener.sim_now()
    finally:
        os.kill(stereo, signal.SIGCONT)
    listener.clear()
    start = _listen(listener, 2.0)
    infos = [m for m in listener.get('/stereo/left/camera_info')
             if stamp_s(m.header.stamp) >= start]
    print(f'\nstereo stopped for 4 s of wall time: sim time went on {held - stopped:.3f} s; '
          f'then {len(infos)} stereo pairs in 2 s of sim time')
    # At most the rest of one render period (0.1 s) passes before the physics waits, and what
    # this process's /clock lagged behind when it stopped the renderer.
    assert held - stopped <= 0.3
    assert _rate(infos, lambda m: stamp_s(m.header.stamp)) == pytest.approx(10.0, rel=0.02)
    assert 'going on without' not in script.output()
