"""The `autonomy_markers` node: /visualization/markers (visualization_msgs/MarkerArray).

Subscribes truck/pose and truck/load_goal (latched, from perception), control/task_trajectory
(the planner's plans) and joint_states (the executed pivot by forward kinematics on the one
model), and publishes the markers of excavator_viz.markers at `rate` [Hz of sim time] when
something changed. It reads nothing of the simulator's truth.
"""
from excavator_common.diagnostics import Diagnostics
from excavator_common.params import declare, Param
from excavator_common.qos import LATCHED, NEWEST, RELIABLE
from excavator_common.spin import spin
from excavator_common.timeutil import stamp_s
from excavator_description.kinematics import ExcavatorKinematics, JOINT_NAMES
from excavator_interfaces.msg import LoadGoal, TaskTrajectory
from excavator_perception.truck_model import TruckModel
from geometry_msgs.msg import PoseWithCovarianceStamped
import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from . import markers as mk


class MarkersNode(Node):

    def __init__(self):
        super().__init__('autonomy_markers')
        p = declare(self, [
            Param('frame_id', 'base_link', 'frame of every marker'),
            Param('rate', 5.0, 'markers are published at most this often, in sim time', 'Hz',
                  0.1, 50.0),
            Param('path_step', 0.02, 'the executed path keeps a point every this far', 'm',
                  0.001, 1.0),
        ])
        self.frame = p['frame_id']
        self.truck = TruckModel()
        self.kin = ExcavatorKinematics()
        self.executed = mk.ExecutedPath(min_step=p['path_step'])
        self._index = None
        self._layers = {}
        self._dirty = False
        self.pub = self.create_publisher(MarkerArray, 'visualization/markers', LATCHED)
        self.create_subscription(PoseWithCovarianceStamped, 'truck/pose', self._on_truck,
                                 LATCHED)
        self.create_subscription(LoadGoal, 'truck/load_goal', self._on_goal, LATCHED)
        self.create_subscription(TaskTrajectory, 'control/task_trajectory', self._on_plan,
                                 RELIABLE)
        self.create_subscription(JointState, 'joint_states', self._on_joints, NEWEST)
        self.diag = Diagnostics(self)
        self.bad_plans = self.diag.drops('plans not drawn')
        self.create_timer(1.0 / p['rate'], self._publish)

    def _on_truck(self, msg: PoseWithCovarianceStamped) -> None:
        pose = msg.pose.pose
        xy_yaw = (pose.position.x, pose.position.y, mk.yaw_of(pose.orientation))
        self._layers['truck'] = mk.truck_markers(self.truck.geoms, xy_yaw, self.frame,
                                                 msg.header.stamp) + [
            mk.bed_marker(self.truck.bed_inside, self.truck.wall_top, xy_yaw, self.frame,
                          msg.header.stamp)]
        self._dirty = True

    def _on_goal(self, msg: LoadGoal) -> None:
        self._layers['goal'] = mk.goal_markers(msg.goal, self.frame, msg.header.stamp)
        self._dirty = True

    def _on_plan(self, msg: TaskTrajectory) -> None:
        try:
            xyz = mk.plan_positions(msg.positions, msg.dims)
        except ValueError as exc:
            self.bad_plans.add(str(exc))
            return
        self._layers['planned_path'] = [mk.path_marker('planned_path', xyz, mk.PLANNED_RGBA,
                                                       self.frame, msg.header.stamp)]
        self.executed.restart(stamp_s(msg.header.stamp))
        self._dirty = True

    def _on_joints(self, msg: JointState) -> None:
        if self._index is None or len(msg.name) != len(self._index[1]):
            names = list(msg.name)
            if any(j not in names for j in JOINT_NAMES):
                return
            self._index = ([names.index(j) for j in JOINT_NAMES], names)
        q = np.asarray(msg.position, dtype=float)[self._index[0]]
        if not np.all(np.isfinite(q)):
            return
        if self.executed.add(stamp_s(msg.header.stamp), self.kin.fk(q)[:3]):
            self._layers['executed_path'] = [mk.path_marker(
                'executed_path', np.array(self.executed.points), mk.EXECUTED_RGBA, self.frame,
                msg.header.stamp)]
            self._dirty = True

    def _publish(self) -> None:
        if not self._dirty:
            return
        self._dirty = False
        self.pub.publish(MarkerArray(markers=[m for layer in self._layers.values()
                                              for m in layer]))


def main(args=None) -> None:
    spin(lambda: [MarkersNode()], args=args, name='autonomy_markers')


if __name__ == '__main__':
    main()
