"""The `dmp_planner` node: the DMP library and truck-load planning, as services.

Services (relative names, under the node's namespace and name):
  dmp_planner/plan_load         excavator_interfaces/PlanLoad
  dmp_planner/learn_from_bag    excavator_interfaces/LearnFromBag
  dmp_planner/list_primitives   excavator_interfaces/ListPrimitives
Subscribes joint_states (start by FK) and truck/load_goal (TRANSIENT_LOCAL: a planner started
later still gets the last goal); publishes control/task_trajectory when a plan is executed.
One single-threaded executor serves everything (a plan_load that arrives during a
learn_from_bag, well under a second, waits); control/status has a node and thread of its own.
"""
import array
import math
import os
from pathlib import Path
import threading
import time
from typing import List, Optional

from excavator_common.diagnostics import Diagnostics, expected_rate
from excavator_common.params import declare, Param
from excavator_common.qos import LATCHED, NEWEST, RELIABLE
from excavator_common.spin import spin
from excavator_common.timeutil import now_s, stamp_s
from excavator_description.collision import Cylinder
from excavator_interfaces.msg import ControlStatus, HeightMap, LoadGoal, Obstacles, TaskTrajectory
from excavator_interfaces.srv import LearnFromBag, ListPrimitives, PlanLoad
import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from .demo_bag import JOINT_NAMES
from .dig import map_from_msg
from .planner import LoadGoalState, Planner, PlannerConfig, position_rms, TIMINGS

# [m] a truck nearer the swing axis than this would stand on the machine: a hand-made goal.
TRUCK_MIN_DISTANCE = 3.0


def default_library_dir() -> str:
    root = os.environ.get('EXCAVATOR_ROOT')
    return str(Path(root) / 'library') if root else str(Path.home() / '.excavator' / 'library')


def _doubles(values: np.ndarray) -> array.array:
    out = array.array('d')
    out.frombytes(np.ascontiguousarray(values, dtype=np.float64).tobytes())
    return out


class PlannerNode(Node):
    """A thin layer over planner.Planner."""

    def __init__(self, **kwargs):
        super().__init__('dmp_planner', **kwargs)
        p = declare(self, [
            Param('library_dir', default_library_dir(), 'directory of the DMP library, one '
                  'JSON file per primitive', read_only=True),
            Param('dt', 0.01, 'plan sample spacing', 's', 0.001, 0.1),
            Param('pos_tol', 0.04, 'the DMP hands over to the finishing blend with x, y, z '
                  'within this of the goal', 'm', 1e-5, 0.2),
            Param('q_tol', 0.04, 'the DMP hands over with q within this of the goal', 'rad',
                  1e-5, 0.2),
            Param('vel_tol', 0.1, 'the DMP hands over with every rate below this', 'm/s, '
                  'rad/s', 1e-5, 1.0),
            Param('finish_time', 0.2, 'duration of the quintic blend that ends a plan at its '
                  'goal, at rest (0: none; the DMP alone runs until within the tolerances)',
                  's', 0.0, 5.0),
            Param('goal_max_age', 2.0, 'a perceived load goal older than this is refused', 's',
                  0.01, 3600.0),
            Param('tau_scale', 1.0, 'plan duration relative to the demonstration', '', 0.2,
                  10.0),
            Param('speed_margin', 0.95, 'joint speeds stay below this share of their limits',
                  '', 0.1, 1.0),
            Param('n_basis', 100, 'Gaussian kernels per dimension when learning', '', 2, 500),
            Param('K', 400.0, 'DMP spring constant at tau = 1 s when learning', '1/s^2', 1.0,
                  1e5),
            Param('alpha', 5.0, 'DMP phase decay when learning: s(tau) = exp(-alpha)', '', 0.1,
                  50.0),
            Param('hold_load', True, 'a load with a payload keeps the bucket curled, its pitch '
                  'at the start, until the bucket is over the perceived bed (carry.py)'),
            Param('hold_margin', 0.3, 'hold_load: the pivot this far inside the bed walls '
                  'before the pitch is handed back', 'm', 0.0, 1.0),
            Param('hold_release', 1.0, 'hold_load: the hand-back of the pitch takes this much '
                  'of the path', 's', 0.1, 5.0),
            Param('frame_id', 'base_link', 'frame of plans and goals'),
            Param('accept_timeout', 2.0, 'with execute: wall time to wait for control to accept '
                  'the plan', 's', 0.0, 60.0),
            expected_rate('expected_joint_state_rate', 100.0, '/joint_states'),
            Param('plan_latency_warn', 0.2, 'plan_load computation time (wall, without '
                  'waiting for control) whose p95 above this warns on /diagnostics, above 10 '
                  'times it errs', 's', 0.001, 10.0),
        ])
        self.frame_id = p['frame_id']
        self.accept_timeout = p['accept_timeout']
        self.planner = Planner(p['library_dir'], PlannerConfig(
            dt=p['dt'], pos_tol=p['pos_tol'], q_tol=p['q_tol'], vel_tol=p['vel_tol'],
            finish_time=p['finish_time'], goal_max_age=p['goal_max_age'],
            tau_scale=p['tau_scale'], speed_margin=p['speed_margin'], n_basis=p['n_basis'],
            K=p['K'], alpha=p['alpha'], hold_load=p['hold_load'], hold_margin=p['hold_margin'],
            hold_release=p['hold_release']))
        self.add_post_set_parameters_callback(self._on_params)
        for error in self.planner.load_errors:
            self.get_logger().error(f'library entry skipped: {error}')
        self.get_logger().info(f'library {self.planner.library_dir}: '
                               f'{", ".join(self.planner.names()) or "empty"}')
        self.diag = Diagnostics(self)
        self.joint_rate = self.diag.rate('joint_states rate', p['expected_joint_state_rate'])
        self.plan_latency = self.diag.latency('plan_load latency', p['plan_latency_warn'],
                                              10.0 * p['plan_latency_warn'])
        self.ignored = self.diag.drops('joint states ignored', word='ignored')
        # A refused request is an answer, not a fault: counted, never worse than OK.
        self.refused = self.diag.drops('requests refused', warn=2**31, word='refused')
        self.internal = self.diag.drops('internal errors', warn=1, error=1, word='raised')
        self._joints: Optional[np.ndarray] = None
        self._goal: Optional[LoadGoalState] = None
        self._obstacles: List[Cylinder] = []   # perception's newest (perception/obstacles)
        self._status: Optional[ControlStatus] = None
        self._status_cv = threading.Condition()
        self._lock = threading.Lock()
        self.create_subscription(JointState, 'joint_states', self._on_joints, RELIABLE)
        self.create_subscription(LoadGoal, 'truck/load_goal', self._on_goal, LATCHED)
        self.create_subscription(Obstacles, 'perception/obstacles', self._on_obstacles, NEWEST)
        self._pile = None   # dig.PileMapState: perception's pile map, for fitting digs
        self.create_subscription(HeightMap, 'perception/pile_map', self._on_pile, LATCHED)
        # control/status arrives while plan_load's callback waits for it: it needs an executor
        # of its own (the node's executor is single-threaded, for speed).
        self._status_node = rclpy.create_node('dmp_planner_status', context=self.context,
                                              parameter_overrides=[Parameter(
                                                  'use_sim_time', Parameter.Type.BOOL,
                                                  self.get_parameter('use_sim_time').value)])
        self._status_node.create_subscription(ControlStatus, 'control/status', self._on_status,
                                              LATCHED)
        self._status_executor = SingleThreadedExecutor(context=self.context)
        self._status_executor.add_node(self._status_node)
        self._status_thread = threading.Thread(target=self._spin_status, daemon=True)
        self._status_thread.start()
        self.traj_pub = self.create_publisher(TaskTrajectory, 'control/task_trajectory',
                                              RELIABLE)
        self.create_service(PlanLoad, 'dmp_planner/plan_load', self._on_plan)
        self.create_service(ListPrimitives, 'dmp_planner/list_primitives', self._on_list)
        self.create_service(LearnFromBag, 'dmp_planner/learn_from_bag', self._on_learn)

    def _spin_status(self) -> None:
        try:
            self._status_executor.spin()
        except Exception:  # noqa: BLE001 - the context goes away at shutdown
            pass

    def destroy_node(self) -> None:
        self._status_executor.shutdown(timeout_sec=1.0)
        self._status_thread.join(timeout=2.0)  # a thread left in rcl's wait aborts the exit
        self._status_node.destroy_node()
        super().destroy_node()

    def _on_params(self, params) -> None:
        cfg = self.planner.config
        for prm in params:
            if hasattr(cfg, prm.name):
                setattr(cfg, prm.name, prm.value)
            elif prm.name == 'accept_timeout':
                self.accept_timeout = prm.value

    # --- inputs -----------------------------------------------------------------------------
    def _on_joints(self, msg: JointState) -> None:
        try:
            idx = [list(msg.name).index(j) for j in JOINT_NAMES]
            q = np.asarray(msg.position, dtype=float)[idx]
        except (ValueError, IndexError):
            self.ignored.add(f'names {list(msg.name)}')
            self.get_logger().warning(f'joint_states without {", ".join(JOINT_NAMES)}: '
                                      f'{list(msg.name)}', throttle_duration_sec=5.0)
            return
        self.joint_rate.tick(stamp_s(msg.header.stamp))
        with self._lock:
            self._joints = q

    def _on_goal(self, msg: LoadGoal) -> None:
        with self._lock:
            o = msg.truck_pose.orientation
            yaw = math.atan2(2.0 * (o.w * o.z + o.x * o.y), 1.0 - 2.0 * (o.y * o.y + o.z * o.z))
            # A goal without a truck (bed_height 0, or a truck on the machine: a hand-made
            # goal) gives no truck to keep clear of; said once.
            x, y = msg.truck_pose.position.x, msg.truck_pose.position.y
            truck = (x, y, yaw, msg.bed_height)
            if not msg.bed_height > 0.0 or math.hypot(x, y) < TRUCK_MIN_DISTANCE:
                truck = None
                self.ignored.add(f'truck/load_goal without a truck (truck at ({x:.2f}, '
                                 f'{y:.2f}) m, bed_height {msg.bed_height:.2f} m): the plans '
                                 'are not checked against a truck')
                self.get_logger().warning(
                    f'truck/load_goal without a truck (at ({x:.2f}, {y:.2f}) m, bed_height '
                    f'{msg.bed_height:.2f} m): plans are not checked against a truck',
                    throttle_duration_sec=10.0)
            self._goal = LoadGoalState(np.asarray(msg.goal, dtype=float), msg.side,
                                       stamp_s(msg.header.stamp), truck)

    def _on_obstacles(self, msg: Obstacles) -> None:
        n = len(msg.x)
        if not all(len(a) == n for a in (msg.y, msg.radius, msg.height)):
            self.ignored.add('perception/obstacles with arrays of different lengths')
            return
        found = [Cylinder(f'obstacle {msg.id[i] if i < len(msg.id) else i}', msg.x[i], msg.y[i],
                          msg.radius[i], msg.height[i]) for i in range(n)]
        with self._lock:
            self._obstacles = found

    def _on_pile(self, msg: HeightMap) -> None:
        pile = map_from_msg(msg)
        if pile is None:
            self.ignored.add('perception/pile_map whose heights do not fill width x height')
            return
        with self._lock:
            self._pile = pile

    def _on_status(self, msg: ControlStatus) -> None:
        with self._status_cv:
            self._status = msg
            self._status_cv.notify_all()

    # --- services ---------------------------------------------------------------------------
    def _on_plan(self, request: PlanLoad.Request, response: PlanLoad.Response):
        try:
            self._plan(request, response)
        except Exception as exc:  # noqa: BLE001 - answer, never die in a callback
            response.success = False
            response.message = f'internal error while planning: {exc!r}'
            self.internal.add(response.message)
            self.get_logger().error(response.message)
        return response

    def _plan(self, request, response) -> None:
        with self._lock:
            joints, goal, obstacles = self._joints, self._goal, list(self._obstacles)
            pile = self._pile
        now = now_s(self.get_clock())
        began = time.monotonic()
        if request.timing >= len(TIMINGS):
            response.success = False
            response.message = (f'timing must be TIMING_DEMONSTRATION (0) or TIMING_OPTIMAL (1), '
                                f'got {request.timing}.')
            self.refused.add(f'plan_load: {response.message}')
            self.get_logger().warning(f'plan_load refused: {response.message}')
            return
        result = self.planner.plan(
            primitive=request.primitive,
            start=list(request.start) if request.use_start else None,
            goal=list(request.goal) if request.use_goal else None,
            joints=joints, load_goal=goal, now=now, time_scale=float(request.time_scale),
            payload_kg=0.0 if request.bucket_empty else None, timing=TIMINGS[request.timing],
            obstacles=obstacles, fill_kg=float(request.fill_kg), pile=pile)
        response.success, response.message = result.success, result.message
        response.primitive = result.primitive
        response.goal = np.asarray(result.goal, dtype=float)
        response.clearance = float(result.clearance)
        response.obstacle = result.obstacle
        if not result.success:
            self.refused.add(f'plan_load: {result.message}')
            self.get_logger().warning(f'plan_load refused: {result.message}')
            return
        traj = self._trajectory_msg(result.plan, result.efforts)
        response.trajectory = traj
        response.duration = float(result.duration)
        response.duration_bound = float(result.duration_bound)
        response.time_over_bound = float(result.time_over_bound)
        response.predicted_fill_kg = float(result.predicted_fill_kg) \
            if math.isfinite(result.predicted_fill_kg) else 0.0
        response.depth_scale = float(result.depth_scale) \
            if math.isfinite(result.depth_scale) else 1.0
        self.plan_latency.add(time.monotonic() - began)
        if request.execute:
            accepted, why = self._execute(traj)
            response.success = accepted
            response.message = f'{result.message}; {why}'
        self.get_logger().info(f'plan_load: {response.message}')

    def _trajectory_msg(self, plan, efforts=None) -> TaskTrajectory:
        msg = TaskTrajectory()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = self.frame_id
        msg.dims = ['x', 'y', 'z', 'q']
        # array.array from raw bytes is the fastest way into a float64[] field of rclpy.
        msg.time_from_start = _doubles(plan.t)
        msg.positions = _doubles(plan.pos)
        msg.velocities = _doubles(plan.vel)
        msg.accelerations = _doubles(plan.acc)
        if efforts is not None:
            msg.efforts = _doubles(efforts)
        return msg

    def _execute(self, traj: TaskTrajectory):
        """Publish the plan; wait for control's status about it, if control is running."""
        if self.traj_pub.get_subscription_count() == 0:
            return False, 'not executed: no controller subscribes to control/task_trajectory'
        self.traj_pub.publish(traj)
        if self.accept_timeout <= 0.0:
            return True, 'handed to control'
        deadline = time.monotonic() + self.accept_timeout
        with self._status_cv:
            while time.monotonic() < deadline:
                st = self._status
                if st is not None and st.trajectory_stamp == traj.header.stamp:
                    if st.code in (ControlStatus.REJECTED, ControlStatus.ESTOP,
                                   ControlStatus.WATCHDOG):
                        return False, f'control refused it ({st.state}): {st.message}'
                    return True, f'control accepted it ({st.state})'
                self._status_cv.wait(0.05)
        return False, (f'control did not confirm within {self.accept_timeout:.1f} s '
                       '(no status about this plan on control/status)')

    def _on_list(self, request, response):
        entries = self.planner.entries()
        response.names = [e.name for e in entries]
        response.tau = [float(e.tau) for e in entries]
        response.fit_rms = [position_rms(e) for e in entries]
        response.samples = [int(e.n_samples) for e in entries]
        response.sources = [','.join(map(str, e.info.get('sources', []))) for e in entries]
        return response

    def _on_learn(self, request, response):
        try:
            result = self.planner.learn(request.bag_path, request.name, request.topic,
                                        request.reverse)
        except Exception as exc:  # noqa: BLE001 - answer, never die in a callback
            response.success, response.message = False, f'internal error: {exc!r}'
            self.internal.add(f'learn_from_bag: {response.message}')
            self.get_logger().error(response.message)
            return response
        response.success, response.message = result.success, result.message
        response.fit_rms, response.samples = float(result.fit_rms), int(result.samples)
        if result.success:
            self.get_logger().info(f'learn_from_bag: {result.message}')
        else:
            self.refused.add(f'learn_from_bag: {result.message}')
            self.get_logger().warning(f'learn_from_bag refused: {result.message}')
        return response


def main(args=None) -> None:
    # One single-threaded executor: a MultiThreadedExecutor doubled plan_load's round trip in
    # rclpy; a plan_load that arrives during a learn_from_bag (well under a second) waits for it.
    spin(lambda: [PlannerNode()], args=args, name='dmp_planner')


if __name__ == '__main__':
    main()
