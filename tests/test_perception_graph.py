"""The truck pose estimator as a user starts it: scripts/start_perception.sh, real DDS.

One estimator runs for the whole module. First it hears recorded sensor bags played by
scripts/play_bag.sh (bags/README.md: a truck on the left, one on the right, none in view, and a
copy of the left bag whose scans stop), then messages that are wrong in every way a sensor
driver can get them wrong, published from this process; then the simulator starts
(scripts/start_sim.sh, real time) and the estimator works live. The bags hold /sim/truck_pose,
which is read here from the file for the comparison and never played.
"""
import math
from pathlib import Path
import signal
import time

from diagnostic_msgs.msg import DiagnosticArray
from excavator_bags.bagio import BagWriter, open_bag
from excavator_interfaces.msg import LoadGoal
from excavator_interfaces.srv import SetTruckPose
from geometry_msgs.msg import PoseWithCovarianceStamped
from graph import DIAGNOSTICS_QOS, fresh_domain, Listener, node_diagnostics, ROOT, ros_env
from graph import Script, stamp_s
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
MONITORS = ('joint_states rate', 'scan/upper rate', 'scan/lower rate',
            'stereo/left/image_raw rate', 'laser estimate latency', 'stereo estimate latency',
            'inputs ignored', 'late sweeps dropped (machine too busy)')


@pytest.fixture(scope='module')
def perception(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('perception')
    domain = fresh_domain()
    env = ros_env(domain)  # the scripts' domain; this process's environment is left alone
    script = Script(['start_perception.sh'], env, tmp / 'perception.log')
    listener = Listener('perception_test', domain=domain)
    listener.record(PoseWithCovarianceStamped, '/truck/pose', LATCHED)
    listener.record(LoadGoal, '/truck/load_goal', LATCHED)
    listener.record(PoseWithCovarianceStamped, f'/{NODE}/lasers/pose', LATCHED)
    listener.record(PoseWithCovarianceStamped, f'/{NODE}/stereo/pose', LATCHED)
    listener.record(PointCloud2, '/stereo/points', qos_profile_sensor_data, keep=2)
    listener.record(Clock, '/clock', RELIABLE, keep=5)
    listener.record(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS, keep=100)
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
    """Play a bag (its /clock, joint states and scans) to the end, at a quarter of its speed.

    The bags test what is found, not how fast: every check is in the bag's sim time, and the
    live test below checks the rate. The slow replay leaves a busy machine's estimator the wall
    time to fit enough of the scans (it drops those it has no time for, by design: a first fit
    from scratch took 2 s on 2 cores at a load average of 15).
    """
    player = Script(['play_bag.sh', str(bag), '--rate', '0.25', '--wait-for-subscribers', '10',
                     '--delay', '0.3', '--topics'] + PLAYED, ctx['env'],
                    ctx['tmp'] / f'play_{name}.log')
    deadline = time.monotonic() + 60.0
    while player.proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    rc = player.stop()
    assert rc == 0, f'play_bag.sh {bag.name} ended with {rc}:\n{player.output()[-2000:]}'


def _bag_stamp_s(stamp) -> float:
    """[s] a stamp read from a bag, as graph.stamp_s computes it for rclpy's messages (bagio's
    message types are not rclpy's, so it is duck-typed)."""
    return (stamp.sec * 1_000_000_000 + stamp.nanosec) * 1e-9


def _truth(bag: Path):
    """The truck's pose (x, y, yaw) recorded in a bag's /sim/truck_pose, and its scan stamps."""
    with open_bag(bag) as b:
        truth = [b.deserialize(m) for m in b.messages(['/sim/truck_pose'])][-1].pose
        scans = [_bag_stamp_s(b.deserialize(m).header.stamp)
                 for m in b.messages(['/scan/upper'])]
    q = truth.orientation
    return (truth.position.x, truth.position.y, 2 * math.atan2(q.z, q.w)), scans


def _since(listener, topic, t):
    return [m for m in listener.get(topic) if stamp_s(m.header.stamp) >= t]


def _wait_for_estimates(ctx, t0: float, n: int, timeout: float = 60.0) -> None:
    """Wait until at least `n` poses stamped from `t0` [s] (sim time) have come, and the
    newest of them has its load goal (published right after it)."""
    listener = ctx['listener']

    def done() -> bool:
        poses = _since(listener, '/truck/pose', t0)
        goals = _since(listener, '/truck/load_goal', t0)
        return len(poses) >= n and bool(goals) and \
            goals[-1].header.stamp == poses[-1].header.stamp

    listener.wait_for(done, timeout, f'{n} estimates stamped from {t0:.3f} s with their goal:\n'
                      + ctx['script'].output()[-2000:])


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
    # Fits may still be running when the player ends: wait until the newest pose has its goal.
    _wait_for_estimates(perception, scans[0], 10)
    poses = _since(listener, '/truck/pose', scans[0])
    goals = _since(listener, '/truck/load_goal', scans[0])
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
    script = perception['script']
    # The reason is logged once a fit has failed, which may be after the player ended.
    listener.wait_for(lambda: 'no truck estimate' in script.output(), 60.0,
                      "the estimator's reason:\n" + script.output()[-2000:])
    assert not _since(listener, '/truck/pose', scans[0])
    assert not _since(listener, '/truck/load_goal', scans[0])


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
    # Synchronise on what is observed, in sim time: the bag's clock has run on for more than
    # 1 s past its last scan, and the estimates of the scans have come (a fit that began while
    # the scans came may end after the player: on a busy machine a fit from scratch is slow).
    listener.wait_sim(scans[-1] + 1.0, "the bag's clock 1 s past its last scan")
    _wait_for_estimates(perception, scans[0], 1)
    poses = _since(listener, '/truck/pose', scans[0])
    goals = _since(listener, '/truck/load_goal', scans[0])
    clock = listener.sim_now()
    last_pose, last_goal = stamp_s(poses[-1].header.stamp), stamp_s(goals[-1].header.stamp)
    # Nothing is stamped after the last scan, although the clock ran on for 1.3 s without
    # scans: what a planner sees is that old.
    assert last_pose <= scans[-1] + 1e-9 and last_goal <= scans[-1] + 1e-9
    assert clock - last_goal > 1.0


def _until_logged(script, words: str, send, timeout: float = 30.0) -> None:
    """Call send() until `words` are in the estimator's log."""
    deadline = time.monotonic() + timeout
    while words not in script.output():
        assert time.monotonic() < deadline, \
            f'no {words!r} in the log after {timeout:.0f} s:\n{script.output()[-3000:]}'
        send()
        time.sleep(0.2)  # pacing only: what is waited for is the log line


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
    clock = iter(500.0 + 0.25 * k for k in range(100000))  # stamps [s], always later
    joints = JointState(name=['swing_joint', 'boom_joint', 'stick_joint', 'bucket_joint'],
                        position=[0.0, -0.6, 1.5, 2.2])
    jpub = listener.node.create_publisher(JointState, '/joint_states', RELIABLE)
    spub = listener.node.create_publisher(LaserScan, '/scan/upper', qos_profile_sensor_data)
    listener.wait_for(lambda: spub.get_subscription_count() > 0 and
                      jpub.get_subscription_count() > 0, 10.0, 'the scan subscriber')

    def scan(*args, **kwargs):
        def send():
            msg = _scan(next(clock), *args, **kwargs)
            joints.header.stamp = msg.header.stamp  # as the simulator does: joints, then scans
            jpub.publish(joints)
            spub.publish(msg)
        return send

    # Each bad message is sent until its warning is seen: a best-effort message may be lost,
    # and the estimator takes only the newest. Warned about once each (throttled for 5 s).
    expected = ['scan/upper: scan ignored: the scan has no ranges']
    _until_logged(script, expected[0], scan([], None))
    # Then empty scans again, at once: not warned about again (throttled).
    for _ in range(3):
        scan([], None)()
    for words, send in (('all 1081 ranges are NaN', scan(math.nan, 1081)),
                        ('none of the 1081 ranges is finite', scan(math.inf, 1081)),
                        ('the scan has 500 ranges', scan(5.0, 500)),
                        ("frame_id 'laser_nowhere' is not a site",
                         scan(5.0, 1081, frame='laser_nowhere'))):
        _until_logged(script, words, send)
        expected.append(words)
    # Small images (64x48): a best-effort 900 KB message from a fresh publisher may be lost in
    # fragments; the checks do not depend on the size. The live test below takes real ones.
    W, H = 64, 48
    infos_l = listener.node.create_publisher(CameraInfo, '/stereo/left/camera_info',
                                             qos_profile_sensor_data)
    infos_r = listener.node.create_publisher(CameraInfo, '/stereo/right/camera_info',
                                             qos_profile_sensor_data)
    left = listener.node.create_publisher(Image, '/stereo/left/image_raw',
                                          qos_profile_sensor_data)
    right = listener.node.create_publisher(Image, '/stereo/right/image_raw',
                                           qos_profile_sensor_data)
    pubs = (infos_l, infos_r, left, right)
    listener.wait_for(lambda: all(p.get_subscription_count() > 0 for p in pubs), 10.0,
                      'camera_info and image subscribers')

    def pair(kind):
        def send():
            t = next(clock)
            if kind == 'contradicting P':  # right P[3] > 0: a negative baseline
                infos_l.publish(_info(t, W, H))
                infos_r.publish(_info(t, W, H, tx=+10.0, side='right'))
            elif kind == 'size':  # the camera info says 640x480
                infos_l.publish(_info(t))
                infos_r.publish(_info(t, tx=-160.0, side='right'))
            else:  # the camera info is right
                infos_l.publish(_info(t, W, H))
                infos_r.publish(_info(t, W, H, tx=-10.0, side='right'))
            lmsg = _image(t, W, H, encoding='mono16') if kind == 'mono16' else \
                _image(t, W, H, size=1000) if kind == 'short' else _image(t, W, H)
            left.publish(lmsg)
            right.publish(_image(t, W, H, side='right'))
        return send

    for words, kind in (('stereo camera_info unusable: right P[3] = 10.0 gives a baseline',
                         'contradicting P'),
                        ("image encoding 'mono16' is not supported", 'mono16'),
                        ('image data has 1000 B', 'short'),
                        ('is 64x48 but camera_info says 640x480', 'size')):
        _until_logged(script, words, pair(kind))
        expected.append(words)
    log = script.output()
    for words in expected:
        assert log.count(words) == 1, f'{words!r} warned {log.count(words)} times (throttled: 1)'
    assert 'Traceback' not in log
    assert script.proc.poll() is None, 'the estimator died'
    # /diagnostics counts every ignored input (each was sent at least once) and warns, with
    # the last reason; the warnings above are throttled, the count is not.

    def ignored():
        arrays = node_diagnostics(listener.get('/diagnostics'), NODE, MONITORS)
        return arrays[-1]['inputs ignored'] if arrays else (0, '', {})
    listener.wait_for(lambda: int(ignored()[2].get('ignored', 0)) >= len(expected), 30.0,
                      f'{len(expected)} ignored inputs on /diagnostics')
    level, message, values = ignored()
    print(f'\n/diagnostics: {message}')
    assert level == 1 and message.startswith(f'{values["ignored"]} ignored; last: ')
    for pub in (jpub, spub) + pubs:
        listener.node.destroy_publisher(pub)
    # Still working: a good bag gives estimates again.
    listener.clear()
    _, scans = _truth(BAGS / 'perception_left')
    _play(perception, BAGS / 'perception_left', 'after_bad_input')
    _wait_for_estimates(perception, scans[0], 5)


# --- live, with the simulator ----------------------------------------------------------------
@pytest.fixture(scope='module')
def live(perception):
    # The truck moves at once (truck_move_time 0): the test reads the estimate right after a
    # move.
    sim = Script(['start_sim.sh', '-p', 'truck_pose:=[1.0, 6.0, 0.0]', '-p',
                  'truck_move_time:=0.0'], perception['env'],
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


def test_live_estimates_at_rate_and_latched_for_late_readers(live):
    listener = live['listener']
    listener.clear()
    listener.wait_for(lambda: listener.get('/clock'), 10.0, '/clock')
    t0 = listener.sim_now()
    listener.wait_sim(t0 + 4.0, '4 s of sim time')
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
    # /diagnostics measures the scan rates in sim time and times the laser fits (wall).

    def measured():
        arrays = node_diagnostics(listener.get('/diagnostics'), NODE, MONITORS)
        return arrays and 'rate [Hz]' in arrays[-1]['scan/upper rate'][2] and \
            'p50 [ms]' in arrays[-1]['laser estimate latency'][2]
    listener.wait_for(measured, 30.0, 'scan rates and fit latencies on /diagnostics')
    d = node_diagnostics(listener.get('/diagnostics'), NODE, MONITORS)[-1]
    print(f"live /diagnostics: {d['scan/upper rate'][1]}; {d['laser estimate latency'][1]}")
    assert float(d['scan/upper rate'][2]['rate [Hz]']) > 0.0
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
    t0 = listener.sim_now()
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
