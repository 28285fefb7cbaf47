"""In-process rclpy test of the state_publisher node: joint states in, /tf out, latched topics.

The node runs in a namespace and with a frame prefix of its own, so that another graph on the
same ROS domain can neither feed it nor be mistaken for it. It waits on messages only.
"""
import os
import time

from excavator_common.qos import LATCHED, reliable
from excavator_description.kinematics import JOINT_NAMES
from excavator_state_publisher.core import RobotTree
from excavator_state_publisher.state_publisher_node import StatePublisher
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

TAG = f'sp{os.getpid()}'
WAIT = 30.0  # [s] of wall time: only ends a hung test


@pytest.fixture
def graph():
    rclpy.init(args=['state_publisher', '--ros-args', '-r', f'__ns:=/{TAG}',
                     '-p', f'frame_prefix:={TAG}/'])
    node = StatePublisher()
    probe = rclpy.create_node('probe', namespace=f'/{TAG}')
    got = {'tf': [], 'static': [], 'description': []}
    mine = f'{TAG}/'

    def on_tf(msg):
        if msg.transforms and msg.transforms[0].child_frame_id.startswith(mine):
            got['tf'].append(msg)

    def on_static(msg):
        if any(t.child_frame_id.startswith(mine) for t in msg.transforms):
            got['static'].append(msg)
    probe.create_subscription(TFMessage, '/tf', on_tf, reliable(100))
    probe.create_subscription(TFMessage, '/tf_static', on_static, LATCHED)
    probe.create_subscription(String, 'robot_description',
                              lambda m: got['description'].append(m), LATCHED)
    pub = probe.create_publisher(JointState, 'joint_states', reliable(10))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    executor.add_node(probe)

    def until(predicate, what):
        deadline = time.monotonic() + WAIT
        while not predicate():
            assert time.monotonic() < deadline, f'timed out waiting for {what}'
            executor.spin_once(timeout_sec=0.05)
    try:
        yield node, pub, got, until
    finally:
        executor.shutdown()
        probe.destroy_node()
        node.destroy_node()
        rclpy.try_shutdown()


def _joint_state(sec, positions, names=JOINT_NAMES):
    msg = JointState(name=list(names), position=[float(p) for p in positions])
    msg.header.stamp.sec = sec
    return msg


def test_joint_states_become_tf_with_their_stamps(graph):
    node, pub, got, until = graph
    until(lambda: got['description'] and got['static'] and pub.get_subscription_count(),
          'the latched topics and the subscription')
    assert got['description'][-1].data == node.urdf
    static = {t.child_frame_id: t for t in got['static'][-1].transforms}
    assert static[f'{TAG}/base_link'].header.frame_id == 'world'
    assert static[f'{TAG}/laser_upper'].header.frame_id == f'{TAG}/turret'

    q = [0.3, -0.2, 1.2, 0.5]
    pub.publish(_joint_state(7, [float('nan')] * 4))  # dropped, with a reason
    pub.publish(_joint_state(8, q))
    until(lambda: got['tf'], '/tf')
    msg = got['tf'][0]
    assert node.dropped == 1
    assert {(t.header.stamp.sec, t.header.stamp.nanosec) for t in msg.transforms} == {(8, 0)}
    expected, _ = RobotTree.from_urdf(node.urdf).moving(JOINT_NAMES, q)
    for t, ref in zip(msg.transforms, expected):
        assert (t.header.frame_id, t.child_frame_id) == (f'{TAG}/{ref.parent}',
                                                         f'{TAG}/{ref.child}')
        tr, r = t.transform.translation, t.transform.rotation
        assert (tr.x, tr.y, tr.z) == pytest.approx(ref.translation, abs=1e-12)
        assert (r.x, r.y, r.z, r.w) == pytest.approx(ref.rotation, abs=1e-12)


def test_publish_frequency_is_checked_and_applied(graph):
    node = graph[0]
    refused = node.set_parameters([Parameter('publish_frequency', value=-1.0)])[0]
    assert not refused.successful and 'publish_frequency' in refused.reason
    assert node.gate.period == 0.0
    assert node.set_parameters([Parameter('publish_frequency', value=50.0)])[0].successful
    assert node.gate.period == pytest.approx(0.02)
    assert node.get_parameter('use_sim_time').value is False  # from the YAML only
