"""The state_publisher node: /joint_states in; /tf, /tf_static and /robot_description out.

At start it generates the URDF from the one MJCF (excavator_description.urdf) and publishes it
on `robot_description` (std_msgs/String, transient local), and the fixed frames on /tf_static
(tf2_msgs/msg/TFMessage, transient local, depth 1): the sensor mounts from the URDF's fixed
joints and `world` -> `base_link` (the MJCF's pose of base_link). Each joint state then becomes
one /tf message, base_link -> turret -> boom -> stick -> bucket, stamped with the joint state's
own stamp (sim time), so that a listener that looks up a time finds the pose of that time.

/tf and /tf_static are absolute, as tf2 expects; `frame_prefix` keeps two machines apart in one
graph. The QoS are tf2_ros's: /tf reliable with a history of 100, /tf_static reliable and
transient local. The transforms come from the core (core.py) on the URDF text itself.
"""
from typing import List

from excavator_common.diagnostics import Diagnostics, expected_rate
from excavator_common.params import declare, Param
from excavator_common.qos import LATCHED, reliable
from excavator_common.spin import spin
from excavator_common.timeutil import stamp_s
from excavator_description.urdf import base_pose, mjcf_to_urdf
from geometry_msgs.msg import TransformStamped
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from .core import RateGate, RobotTree, Transform

TF_QOS = reliable(100)  # tf2_ros's DynamicBroadcasterQoS
# Reliable, 1 s of joint states at 100 Hz: a process starved for a while catches up, and /tf
# (recorded in bags) keeps every joint state.
JOINT_QOS = reliable(100)


class StatePublisher(Node):
    """Publishes the machine's frames from its joint states and its model."""

    def __init__(self) -> None:
        super().__init__('state_publisher')
        p = declare(self, [
            Param('model', '', "MJCF file of the machine; empty: excavator_description's "
                  'mjcf/excavator.xml', read_only=True),
            Param('publish_frequency', 0.0, 'the most /tf messages per second of sim time; '
                  '0: one per joint state', 'Hz', 0.0, 10000.0),
            Param('world_frame', 'world', 'parent frame of base_link on /tf_static; empty: no '
                  'world frame', read_only=True),
            Param('frame_prefix', '', 'put before every frame id of the machine (two machines '
                  'in one graph)', read_only=True),
            expected_rate('expected_joint_state_rate', 100.0, '/joint_states'),
            Param('max_age', 0.05, "/diagnostics warns when a joint state's age at its /tf "
                  '(sim time) has a p95 above this, and errs above 4 times it', 's', 0.001,
                  10.0),
        ])
        self.prefix = p['frame_prefix']
        try:
            self.urdf = mjcf_to_urdf(p['model'] or None)
            self.tree = RobotTree.from_urdf(self.urdf)
            base = base_pose(p['model'] or None)
        except (OSError, ValueError) as exc:
            raise ValueError(f'cannot make the robot description: {exc}') from None
        self.gate = RateGate(p['publish_frequency'])
        self.add_post_set_parameters_callback(self._on_set)
        self.world_frame = p['world_frame']
        self.base = Transform(self.world_frame, self.tree.root, *base)
        self.diag = Diagnostics(self)
        self.joint_rate = self.diag.rate('joint_states rate', p['expected_joint_state_rate'])
        self.age = self.diag.latency('joint state age at /tf', warn_s=p['max_age'],
                                     error_s=4.0 * p['max_age'])
        self.drops = self.diag.drops('joint states dropped')
        self.warned_missing = False
        self.published = 0

        self.tf_pub = self.create_publisher(TFMessage, '/tf', TF_QOS)
        self.static_pub = self.create_publisher(TFMessage, '/tf_static', LATCHED)
        self.description_pub = self.create_publisher(String, 'robot_description', LATCHED)
        self.create_subscription(JointState, 'joint_states', self._on_joint_state,
                                 JOINT_QOS)
        self._publish_latched()
        self.get_logger().info(
            f'{len(self.tree.moving_joints)} moving joints, {len(self.tree.static())} fixed '
            f'frames; robot_description {len(self.urdf)} bytes')

    @property
    def dropped(self) -> int:
        """Joint states dropped so far (the /diagnostics counter's)."""
        return self.drops.count

    def _on_set(self, params: List[Parameter]) -> None:
        for param in params:
            if param.name == 'publish_frequency':
                self.gate = RateGate(float(param.value))

    def _frame(self, name: str) -> str:
        return self.prefix + name

    def _msg(self, t: Transform, stamp, prefix_parent: bool = True) -> TransformStamped:
        msg = TransformStamped()
        msg.header.stamp = stamp
        msg.header.frame_id = self._frame(t.parent) if prefix_parent else t.parent
        msg.child_frame_id = self._frame(t.child)
        tr, q = msg.transform.translation, msg.transform.rotation
        tr.x, tr.y, tr.z = t.translation
        q.x, q.y, q.z, q.w = t.rotation
        return msg

    def _publish_latched(self) -> None:
        self.description_pub.publish(String(data=self.urdf))
        stamp = self.get_clock().now().to_msg()
        transforms = [self._msg(t, stamp) for t in self.tree.static()]
        if self.world_frame:
            transforms.append(self._msg(self.base, stamp, prefix_parent=False))
        self.static_pub.publish(TFMessage(transforms=transforms))

    def _on_joint_state(self, msg: JointState) -> None:
        stamp = msg.header.stamp
        t = stamp_s(stamp)
        self.joint_rate.tick(t)
        if not self.gate.due(t):
            return
        try:
            moving, missing = self.tree.moving(msg.name, msg.position)
        except ValueError as exc:
            self.drops.add(str(exc))
            self.get_logger().warning(f'joint state dropped ({self.dropped} so far): {exc}',
                                      throttle_duration_sec=5.0)
            return
        if missing and not self.warned_missing:
            self.warned_missing = True
            self.get_logger().warning(f'joint_states lack {missing}: their frames get no /tf')
        if not moving:
            return
        self.tf_pub.publish(TFMessage(transforms=[self._msg(tr, stamp) for tr in moving]))
        self.age.add(self.get_clock().now().nanoseconds * 1e-9 - t)
        self.published += 1


def main(args=None) -> None:
    spin(lambda: [StatePublisher()], args=args, name='state_publisher')


if __name__ == '__main__':
    main()
