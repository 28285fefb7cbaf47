"""The truck pose estimator as a user starts it: scripts/start_perception.sh, real DDS.

One estimator runs for the whole module. First it hears recorded sensor bags played by
scripts/play_bag.sh (bags/README.md: a truck on the left, one on the right, none in view, and a
copy of the left bag whose scans stop), then messages that are wrong in every way a sensor
driver can get them wrong, published from this process; then the simulator starts
(scripts/start_sim.sh, real time) and the estimator works live. The bags hold /sim/truck_pose,
which is read here from the file for the comparison and never played.
"""
import math
import os
from pathlib import Path
import signal
import time

from excavator_interfaces.msg import LoadGoal
from excavator_interfaces.srv import SetTruckPose
from excavator_bags.bagio import BagWriter, open_bag
from geometry_msgs.msg import PoseWithCovarianceStamped
from graph import fresh_domain, Listener, ROOT, ros_env, Script, stamp_s
import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState, LaserScan, PointCloud2
import yaml

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
BAGS = ROOT / 'bags'
CONFIG = ROOT / 'ros2_ws' / 'src' / 'excavator_perception' / 'config' / 'perception.yaml'
PLAYED = ['/clock', '/joint_states', '/scan/upper', '/scan/lower']
NODE = 'truck_pose_estimator'


@pytest.fixture(scope='module')
def perception(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('perception')
    domain = fresh_domain()
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    env = ros_env(domain)
    script = Script(['start_perception.sh'], env, tmp / 'perception.log')
    listener = Listener('perception_test')
    listener.record(PoseWithCovarianceStamped, '/truck/pose', LATCHED)
    listener.record(LoadGoal, '/truck/load_goal', LATCHED)
    listener.record(PoseWithCovarianceStamped, f'/{NODE}/lasers/pose', LATCHED)
    listener.record(PoseWithCovarianceStamped, f'/{NODE}/stereo/pose', LATCHED)
    listener.record(PointCloud2, '/stereo/points', qos_profile_sensor_data, keep=2)
    listener.record(Clock, '/clock', RELIABLE, keep=5)
    try:
        listener.wait_for(lambda: 'estimating the truck' in script.output(), 60.0,
                          'the estimator to start:\n' + script.output()[-2000:])
        yield {'script': script, 'listener': listener, 'env': env, 'tmp': tmp}
    finally:
        listener.close()
        rc = script.stop(signal.SIGTERM)
        assert rc in (0, -15, 143), f'start_perception.sh ended with {rc}:\n' \
            f'{script.output()[-3000:]}'


def _play(ctx, bag: Path, name: str) -> None:
    """Play a bag (its /clock, joint states and scans) to the end."""
    player = Script(['play_bag.sh', str(bag), '--wait-for-subscribers', '10', '--delay', '0.3',
                     '--topics'] + PLAYED, ctx['env'], ctx['tmp'] / f'play_{name}.log')
    deadline = time.monotonic() + 60.0
    while player.proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    rc = player.stop()
    assert rc == 0, f'play_bag.sh {bag.name} ended with {rc}:\n{player.output()[-2000:]}'


def _truth(bag: Path):
    """The truck's pose (x, y, yaw) recorded in a bag's /sim/truck_pose, and its scan stamps."""
    with open_bag(bag) as b:
        truth = [b.deserialize(m) for m in b.messages(['/sim/truck_pose'])][-1].pose
        scans = [stamp_s(b.deserialize(m).header.stamp) for m in b.messages(['/scan/upper'])]
    q = truth.orientation
    return (truth.position.x, truth.position.y, 2 * math.atan2(q.z, q.w)), scans


def _xyyaw(msg):
    p = msg.pose.pose if hasattr(msg, 'pose') else msg
    return p.position.x, p.position.y, 2 * math.atan2(p.orientation.z, p.orientation.w)


@pytest.mark.parametrize('bag, side', [('perception_left', 'left'),
                                       ('perception_right', 'right')])
def test_replayed_trucks_are_found_on_their_side(perception, bag, side):
    listener = perception['listener']
    listener.clear()
    truth, scans = _truth(BAGS / bag)
    _play(perception, BAGS / bag, bag)
    poses = [m for m in listener.get('/truck/pose') if stamp_s(m.header.stamp) >= scans[0]]
    goals = [m for m in listener.get('/truck/load_goal') if stamp_s(m.header.stamp) >= scans[0]]
    assert len(poses) >= 10, f'{len(poses)} estimates from {len(scans)} scans'
    # Stamped with the scans they came from, in base_link.
    assert {stamp_s(m.header.stamp) for m in poses} <= set(scans)
    assert all(m.header.frame_id == 'base_link' for m in poses)
    for m in poses[2:]:
        x, y, yaw = _xyyaw(m)
        assert math.hypot(x - truth[0], y - truth[1]) < 0.03, (x, y, truth)
        assert abs(yaw - truth[2]) < math.radians(0.5)
    cov = np.array(poses[-1].pose.covariance).reshape(6, 6)
    assert np.all(np.diag(cov) > 0) and np.all(np.sqrt(np.diag(cov)[[0, 1]]) < 0.05)
    goal = goals[-1]
    assert goal.side == side
    assert goal.header.stamp == poses[-1].header.stamp
    assert goal.bed_height == pytest.approx(2.5, abs=0.01)
    assert math.hypot(goal.goal[0] - truth[0], goal.goal[1] - truth[1]) < 1.5
    q_dump = yaml.safe_load(CONFIG.read_text())[NODE]['ros__parameters']['q_dump']
    assert goal.goal[2] > 2.5 + 1.0 and goal.goal[3] == pytest.approx(q_dump)
    x, y, _ = _xyyaw(goal.truck_pose)
    assert math.hypot(x - truth[0], y - truth[1]) < 0.03


def test_a_bag_without_a_truck_gives_no_estimate(perception):
    listener = perception['listener']
    _, scans = _truth(BAGS / 'perception_no_truck')
    listener.clear()
    _play(perception, BAGS / 'perception_no_truck', 'no_truck')
    assert not [m for m in listener.get('/truck/pose') if stamp_s(m.header.stamp) >= scans[0]]
    assert not [m for m in listener.get('/truck/load_goal')
                if stamp_s(m.header.stamp) >= scans[0]]
    assert 'no truck estimate' in perception['script'].output()


def _scans_stop(src: Path, dst: Path, after: float) -> float:
    """Copy a bag, dropping its scans `after` [s] from its start; return the cut's sim time."""
    with open_bag(src) as b, BagWriter(dst, zstd=True) as out:
        start = None
        for info in b.topics.values():
            out.add_topic(info.name, info.msgtype, info.qos)
        for m in b.messages():
            start = m.timestamp if start is None else start
            if m.topic.startswith('/scan/') and m.timestamp - start > after * 1e9:
                continue
            out.write(m.topic, m.timestamp, m.data)
    return (start + after * 1e9) * 1e-9


def test_when_the_scans_stop_the_estimate_goes_stale(perception):
    listener = perception['listener']
    bag = perception['tmp'] / 'scans_stop'
    _scans_stop(BAGS / 'perception_left', bag, 0.8)
    _, scans = _truth(bag)
    listener.clear()
    _play(perception, bag, 'scans_stop')
    poses = [m for m in listener.get('/truck/pose') if stamp_s(m.header.stamp) >= scans[0]]
    goals = [m for m in listener.get('/truck/load_goal') if stamp_s(m.header.stamp) >= scans[0]]
    assert poses and goals, 'no estimate while the scans came'
    clock = stamp_s(listener.get('/clock')[-1].clock)
    last_pose, last_goal = stamp_s(poses[-1].header.stamp), stamp_s(goals[-1].header.stamp)
    assert last_pose <= scans[-1] + 1e-9 and last_goal <= scans[-1] + 1e-9
    # The clock ran on for 1.3 s without scans: what a planner sees is that old.
    assert clock - last_goal > 1.0


def _publish_bad(listener, topic, msg_type, msgs, qos=qos_profile_sensor_data):
    pub = listener.node.create_publisher(msg_type, topic, qos)
    listener.wait_for(lambda: pub.get_subscription_count() > 0, 10.0, f'a subscriber of {topic}')
    for m in msgs:
        pub.publish(m)
        time.sleep(0.05)
    return pub


def _scan(t, ranges, n=None, frame='laser_upper'):
    m = LaserScan()
    m.header.stamp.sec, m.header.stamp.nanosec = int(t), int((t % 1) * 1e9)
    m.header.frame_id = frame
    m.angle_min, m.angle_max = math.radians(-135.0), math.radians(135.0)
    m.angle_increment = math.radians(0.25)
    m.range_min, m.range_max = 0.1, 30.0
    m.ranges = [float(r) for r in ranges] if n is None else [float(ranges)] * n
    return m


def _image(t, width=640, height=480, encoding='rgb8', size=None, side='left'):
    m = Image()
    m.header.stamp.sec, m.header.stamp.nanosec = int(t), int((t % 1) * 1e9)
    m.header.frame_id = f'stereo_{side}_optical'
    m.width, m.height, m.encoding = width, height, encoding
    channels = {'rgb8': 3, 'mono16': 2}.get(encoding, 3)
    m.step = width * channels
    m.data = bytes(size if size is not None else m.step * height)
    return m


def _info(t, width=640, height=480, tx=0.0, side='left'):
    m = CameraInfo()
    m.header.stamp.sec, m.header.stamp.nanosec = int(t), int((t % 1) * 1e9)
    m.header.frame_id = f'stereo_{side}_optical'
    m.width, m.height = width, height
    m.k = [320.0, 0.0, 319.5, 0.0, 320.0, 239.5, 0.0, 0.0, 1.0]
    m.p = [320.0, 0.0, 319.5, tx, 0.0, 320.0, 239.5, 0.0, 0.0, 0.0, 1.0, 0.0]
    return m


def test_bad_input_is_warned_about_once_and_survived(perception):
    listener, script = perception['listener'], perception['script']
    t0 = 500.0
    joints = JointState(name=['swing_joint', 'boom_joint', 'stick_joint', 'bucket_joint'],
                        position=[0.0, -0.6, 1.5, 2.2])
    jpub = listener.node.create_publisher(JointState, '/joint_states', RELIABLE)
    spub = listener.node.create_publisher(LaserScan, '/scan/upper', qos_profile_sensor_data)
    listener.wait_for(lambda: spub.get_subscription_count() > 0 and
                      jpub.get_subscription_count() > 0, 10.0, 'the scan subscriber')
    time.sleep(0.5)
    scans = [_scan(t0 + 0.1, [], None), _scan(t0 + 0.2, math.nan, 1081),
             _scan(t0 + 0.3, math.inf, 1081), _scan(t0 + 0.4, 5.0, 500),
             _scan(t0 + 0.5, 5.0, 1081, frame='laser_nowhere')]
    # Then empty scans again: warned about once only (throttled).
    scans += [_scan(t0 + 0.6 + 0.1 * i, [], None) for i in range(3)]
    for scan in scans:
        joints.header.stamp = scan.header.stamp  # as the simulator does: joints, then scans
        jpub.publish(joints)
        time.sleep(0.02)
        spub.publish(scan)
        time.sleep(0.1)
    # Small images (64x48): a best-effort 900 KB message from a fresh publisher may be lost in
    # fragments; the checks do not depend on the size. The live test below takes real ones.
    W, H = 64, 48
    infos_l = _publish_bad(listener, '/stereo/left/camera_info', CameraInfo,
                           [_info(t0 + 1.0, W, H)] * 3)
    infos_r = _publish_bad(listener, '/stereo/right/camera_info', CameraInfo,
                           [_info(t0 + 1.0, W, H, tx=+10.0, side='right')] * 3)  # baseline < 0
    left = listener.node.create_publisher(Image, '/stereo/left/image_raw',
                                          qos_profile_sensor_data)
    right = listener.node.create_publisher(Image, '/stereo/right/image_raw',
                                           qos_profile_sensor_data)
    listener.wait_for(lambda: right.get_subscription_count() > 0 and
                      left.get_subscription_count() > 0, 10.0, 'image subscribers')
    time.sleep(0.5)
    # Each bad pair three times; every kind is warned about once (throttled).
    for t, kind in ((t0 + 1.0, 'contradicting P'), (t0 + 2.0, 'mono16'), (t0 + 3.0, 'short'),
                    (t0 + 4.0, 'size')):
        if kind == 'mono16':  # from now on the camera info is right
            infos_r.publish(_info(t0 + 1.8, W, H, tx=-10.0, side='right'))
        if kind == 'size':    # the camera info says 640x480
            infos_l.publish(_info(t0 + 3.8))
            infos_r.publish(_info(t0 + 3.8, tx=-160.0, side='right'))
        for k in range(3):
            ts = t + 0.25 * k
            lmsg = _image(ts, W, H, encoding='mono16') if kind == 'mono16' else \
                _image(ts, W, H, size=1000) if kind == 'short' else _image(ts, W, H)
            left.publish(lmsg)
            right.publish(_image(ts, W, H, side='right'))
            time.sleep(0.3)
    expected = ['scan/upper: scan ignored: the scan has no ranges',
                'all 1081 ranges are NaN', 'none of the 1081 ranges is finite',
                'the scan has 500 ranges', "frame_id 'laser_nowhere' is not a site",
                'stereo camera_info unusable: right P[3] = 10.0 gives a baseline',
                "image encoding 'mono16' is not supported",
                'image data has 1000 B',
                'is 64x48 but camera_info says 640x480']
    listener.wait_for(lambda: all(w in script.output() for w in expected), 15.0,
                      'every warning:\n' + script.output()[-3000:])
    log = script.output()
    for words in expected:
        assert log.count(words) == 1, f'{words!r} warned {log.count(words)} times (throttled: 1)'
    assert 'Traceback' not in log
    assert script.proc.poll() is None, 'the estimator died'
    for pub in (jpub, spub, infos_l, infos_r, left, right):
        listener.node.destroy_publisher(pub)
    # Still working: a good bag gives estimates again.
    listener.clear()
    _play(perception, BAGS / 'perception_left', 'after_bad_input')
    assert len(listener.get('/truck/pose')) >= 5


# --- live, with the simulator ----------------------------------------------------------------
@pytest.fixture(scope='module')
def live(perception):
    sim = Script(['start_sim.sh', '-p', 'truck_pose:=[1.0, 6.0, 0.0]'], perception['env'],
                 perception['tmp'] / 'sim.log')
    listener = perception['listener']
    listener.record(LaserScan, '/scan/upper', qos_profile_sensor_data, keep=400)
    try:
        listener.wait_for(lambda: listener.get('/scan/upper'), 90.0,
                          'the simulator:\n' + sim.output()[-2000:])
        yield perception
    finally:
        rc = sim.stop(signal.SIGTERM)
        assert rc in (0, 143), f'start_sim.sh ended with {rc}:\n{sim.output()[-3000:]}'


def _since(listener, topic, t):
    return [m for m in listener.get(topic) if stamp_s(m.header.stamp) >= t]


def test_live_estimates_at_rate_and_latched_for_late_readers(live):
    listener = live['listener']
    listener.clear()
    listener.wait_for(lambda: listener.get('/clock'), 10.0, '/clock')
    t0 = stamp_s(listener.get('/clock')[-1].clock)
    listener.wait_for(lambda: stamp_s(listener.get('/clock')[-1].clock) > t0 + 4.0, 60.0,
                      '4 s of sim time')
    poses = _since(listener, '/truck/pose', t0 + 1.0)
    stamps = sorted(stamp_s(m.header.stamp) for m in poses)
    assert len(stamps) > 10
    rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
    assert rate >= 10.0, f'{rate:.1f} Hz of sim time'
    for m in poses:
        x, y, yaw = _xyyaw(m)
        assert math.hypot(x - 1.0, y - 6.0) < 0.03 and abs(yaw) < math.radians(0.5)
    # Wall latency, scan arrival here -> estimate arrival here: reported, not asserted.
    arrivals = {stamp_s(s.header.stamp) for s in listener.get('/scan/upper')}
    print(f'\nlive: {rate:.1f} Hz of sim time; {len(arrivals & set(stamps))} estimates matched '
          'to scans')
    # A late reader still gets the last pose and goal (TRANSIENT_LOCAL, depth 1).
    got = []
    sub = listener.node.create_subscription(LoadGoal, '/truck/load_goal', got.append, LATCHED)
    listener.wait_for(lambda: got, 10.0, 'the latched load goal')
    listener.node.destroy_subscription(sub)
    assert got[0].side == 'left'
    # The estimator never reads the ground truth, and owns its outputs.
    subs = listener.node.get_subscriptions_info_by_topic('/sim/truck_pose')
    assert NODE not in [s.node_name for s in subs]
    for topic in ('/truck/pose', '/truck/load_goal', '/stereo/points'):
        pubs = listener.node.get_publishers_info_by_topic(topic)
        assert [p.node_name for p in pubs] == [NODE], topic
    pose_pub = listener.node.get_publishers_info_by_topic('/truck/pose')[0]
    assert pose_pub.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert pose_pub.qos_profile.reliability == ReliabilityPolicy.RELIABLE


def test_live_stereo_sees_a_truck_in_front_and_publishes_points(live):
    listener = live['listener']
    request = SetTruckPose.Request()
    request.pose.position.x, request.pose.position.y = 7.0, 3.0
    request.pose.orientation.w, request.pose.orientation.z = math.cos(0.15), math.sin(0.15)
    answer = listener.call(SetTruckPose, '/mujoco_sim/set_truck_pose', request)
    assert answer.success, answer.message
    t0 = stamp_s(listener.get('/clock')[-1].clock)
    listener.wait_for(lambda: _since(listener, f'/{NODE}/stereo/pose', t0 + 0.5), 60.0,
                      'a stereo estimate of the moved truck:\n' + live['script'].output()[-2000:])
    m = _since(listener, f'/{NODE}/stereo/pose', t0 + 0.5)[-1]
    x, y, yaw = _xyyaw(m)
    assert math.hypot(x - 7.0, y - 3.0) < 0.12 and abs(yaw - 0.3) < math.radians(1.5)
    listener.wait_for(lambda: listener.get('/stereo/points'), 30.0, 'a stereo/points cloud')
    cloud = listener.get('/stereo/points')[-1]
    assert cloud.header.frame_id == 'base_link' and cloud.width > 500
    assert [f.name for f in cloud.fields] == ['x', 'y', 'z', 'rgb']
    # The fused estimate may come a cycle after the stereo one.
    listener.wait_for(lambda: _since(listener, '/truck/pose', t0 + 0.5), 30.0,
                      'a fused estimate of the moved truck')
    fused = _since(listener, '/truck/pose', t0 + 0.5)[-1]
    x, y, _ = _xyyaw(fused)
    assert math.hypot(x - 7.0, y - 3.0) < 0.03
