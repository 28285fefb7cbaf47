"""/tf, /tf_static and /robot_description on the wire: the simulator and the state publisher as a
user starts them (scripts/start_sim.sh, scripts/start_state_publisher.sh), over real DDS.

This process drives the arm (gravity compensation and a PD to slow sinusoids, one effort command
per joint state, so that the simulator's lockstep paces it) and listens. Every /tf message must
carry a joint state's stamp, and the bucket frame composed from it must be the FK of that joint
state. Everything waits on messages and sim time, never on wall-clock sleeps.
"""
import math
import signal
import xml.etree.ElementTree as ET

from excavator_common.timeutil import stamp_s
from excavator_description.kinematics import ExcavatorKinematics, JOINT_NAMES
from excavator_description.urdf import mjcf_to_urdf
from excavator_state_publisher.core import compose, RobotTree, Transform
from graph import fresh_domain, Listener, ros_env, Script
import numpy as np
import pinocchio as pin
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from tf2_msgs.msg import TFMessage

RELIABLE = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
CHAIN = ('base_link', 'turret', 'boom', 'stick', 'bucket')
SENSORS = ('laser_upper', 'laser_lower', 'laser_low',
           'stereo_left_optical', 'stereo_right_optical',
           'boom_stereo_left_optical', 'boom_stereo_right_optical')
TYPES = {'/tf': 'tf2_msgs/msg/TFMessage', '/tf_static': 'tf2_msgs/msg/TFMessage',
         '/robot_description': 'std_msgs/msg/String'}
# The arm's motion: centre [rad], amplitude [rad], period [s] of sim time, per joint.
CENTRE = np.array([0.0, -0.6, 1.5, 1.8])
AMPLITUDE = np.array([0.6, 0.15, 0.2, 0.3])
PERIOD = np.array([6.0, 5.0, 4.0, 3.0])
KP = np.array([1.0e5, 4.0e5, 1.5e5, 3.0e4])   # [N*m/rad]
KD = np.array([1.5e5, 3.0e5, 8.0e4, 1.0e4])   # [N*m*s/rad]
SPAN = 4.0  # [s] of sim time over which /tf is compared with /joint_states


class ArmDriver:
    """One effort command per joint state: gravity + PD to the sinusoids above."""

    def __init__(self, listener: Listener, kin: ExcavatorKinematics):
        self.kin = kin
        self.pub = listener.node.create_publisher(Float64MultiArray,
                                                  '/effort_controller/commands', 10)
        listener.node.create_subscription(JointState, '/joint_states', self.on_joints, RELIABLE)

    def on_joints(self, msg: JointState) -> None:
        t = stamp_s(msg.header.stamp)
        q, qd = np.array(msg.position), np.array(msg.velocity)
        target = CENTRE + AMPLITUDE * np.sin(2.0 * math.pi * t / PERIOD)
        tau = self.kin.gravity_torques(q) + KP * (target - q) - KD * qd
        self.pub.publish(Float64MultiArray(data=self.kin.clip_effort(tau).tolist()))


@pytest.fixture(scope='module')
def kin():
    return ExcavatorKinematics()


@pytest.fixture(scope='module')
def graph(tmp_path_factory, kin):
    domain = fresh_domain()
    env = ros_env(domain)
    logs = tmp_path_factory.mktemp('tf')
    listener = Listener('tf_test', domain)
    listener.record(Clock, '/clock', RELIABLE, keep=500)
    listener.record(JointState, '/joint_states', RELIABLE, keep=3000)
    listener.record(TFMessage, '/tf', RELIABLE, keep=3000)
    listener.record(TFMessage, '/tf_static', LATCHED, keep=10)
    listener.record(String, '/robot_description', LATCHED, keep=10)
    ArmDriver(listener, kin)
    scripts = [Script(['start_sim.sh', '--no-stereo', '--no-lasers'], env, logs / 'sim.log'),
               Script(['start_state_publisher.sh'], env, logs / 'state_publisher.log')]

    def output() -> str:
        return '\n'.join(f'--- {s.log_path.name}\n{s.output()[-2000:]}' for s in scripts)
    try:
        listener.wait_for(lambda: listener.get('/tf') and listener.get('/robot_description')
                          and listener.get('/tf_static'), 120.0,
                          '/tf, /tf_static and /robot_description (are the scripts starting?)\n'
                          + output())
        yield listener
    finally:
        listener.close()
        for script in reversed(scripts):
            rc = script.stop(signal.SIGTERM)
            assert rc in (0, 143), f'{script.log_path.name}: exit {rc}\n{output()}'


def _key(stamp):
    return stamp.sec, stamp.nanosec


def _transform(msg) -> Transform:
    t, r = msg.transform.translation, msg.transform.rotation
    return Transform(msg.header.frame_id, msg.child_frame_id, (t.x, t.y, t.z),
                     (r.x, r.y, r.z, r.w))


def test_the_topics_have_upstreams_type_names(graph):
    def types():
        return dict(graph.node.get_topic_names_and_types())
    graph.wait_for(lambda: all(types().get(t) == [n] for t, n in TYPES.items()), 30.0,
                   f'the types {TYPES}; have {types()}')
    for topic in TYPES:
        info = graph.node.get_publishers_info_by_topic(topic)
        assert [i.node_name for i in info] == ['state_publisher'], topic
    static = graph.node.get_publishers_info_by_topic('/tf_static')[0].qos_profile
    assert static.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert static.reliability == ReliabilityPolicy.RELIABLE


def test_robot_description_is_the_urdf_of_the_mjcf(graph):
    text = graph.get('/robot_description')[-1].data
    assert text == mjcf_to_urdf()
    names = {e.get('name') for e in ET.fromstring(text).findall('joint')}
    assert set(JOINT_NAMES) <= names
    assert pin.buildModelFromXML(text).nv == 4


def test_tf_static_holds_the_sensor_mounts_and_the_world(graph):
    transforms = {m.child_frame_id: m for m in graph.get('/tf_static')[-1].transforms}
    world = transforms['base_link']
    assert world.header.frame_id == 'world'
    assert _transform(world).translation == (0.0, 0.0, 0.0)
    assert _transform(world).rotation == (0.0, 0.0, 0.0, 1.0)
    expected = {t.child: t for t in RobotTree.from_urdf(mjcf_to_urdf()).static()}
    assert set(SENSORS) <= set(transforms)
    for name, ref in expected.items():
        got = _transform(transforms[name])
        assert got.parent == ref.parent
        np.testing.assert_allclose(got.translation, ref.translation, atol=1e-12)
        np.testing.assert_allclose(got.rotation, ref.rotation, atol=1e-12)


def test_the_bucket_frame_from_tf_is_the_fk_of_the_joint_state_with_its_stamp(graph, kin):
    """Over SPAN s of sim time: each /tf message has one joint state's stamp, and its bucket
    frame is the FK of that joint state; nearly every joint state got its /tf."""
    graph.wait_for(lambda: graph.sim_now() > 0.0, 30.0, '/clock')
    start = graph.sim_now()
    end = start + SPAN
    graph.wait_sim(end + 0.5, f'{SPAN} s of sim time of /tf')
    joints = {_key(m.header.stamp): m for m in graph.get('/joint_states')
              if start <= stamp_s(m.header.stamp) <= end}
    tfs = [m for m in graph.get('/tf') if m.transforms
           and start <= stamp_s(m.transforms[0].header.stamp) <= end]
    assert len(joints) >= 100, f'only {len(joints)} joint states in {SPAN} s of sim time'
    errors, pitch_errors, swings = [], [], []
    for tf in tfs:
        stamps = {_key(t.header.stamp) for t in tf.transforms}
        assert len(stamps) == 1, 'one /tf message carries one joint state stamp'
        key = stamps.pop()
        assert key in joints, f'/tf stamped {key}: no joint state has that stamp'
        js = joints[key]
        by_child = {t.child_frame_id: _transform(t) for t in tf.transforms}
        assert set(by_child) == set(CHAIN[1:])
        assert [by_child[c].parent for c in CHAIN[1:]] == list(CHAIN[:-1])
        pose = by_child['turret']
        for child in CHAIN[2:]:
            pose = compose(pose, by_child[child])
        q = np.array([js.position[js.name.index(n)] for n in JOINT_NAMES])
        task = kin.fk(q)
        errors.append(np.linalg.norm(np.array(pose.translation) - task[:3]))
        rot = pin.Quaternion(pose.rotation[3], *pose.rotation[:3]).toRotationMatrix()
        expect = pin.exp3(np.array([0.0, 0.0, q[0]])) @ pin.exp3(np.array([0.0, task[3], 0.0]))
        pitch_errors.append(np.linalg.norm(pin.log3(rot.T @ expect)))
        swings.append(q[0])
    # Reliable all the way; a share is allowed to go missing only on a starved machine.
    assert len(tfs) >= 0.95 * len(joints), f'{len(tfs)} /tf for {len(joints)} joint states'
    # The arm moved over the span, so that matching the wrong joint state would show.
    assert max(swings) - min(swings) > 0.1, f'swing range {max(swings) - min(swings):.3f} rad'
    print(f'{len(tfs)} /tf messages for {len(joints)} joint states: bucket pivot error max '
          f'{max(errors):.2e} m, orientation max {max(pitch_errors):.2e} rad, swing range '
          f'{max(swings) - min(swings):.2f} rad')
    assert max(errors) < 1e-3
    assert max(pitch_errors) < 1e-6
