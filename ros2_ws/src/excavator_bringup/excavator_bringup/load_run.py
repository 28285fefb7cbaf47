"""One autonomous truck load over the running graph, observed and measured.

The steps are the paper's (section 4.4): the library holds primitives learned from operator
demonstrations (learned here from the shipped bags when missing); perception finds the truck and
publishes the dump goal; plan_load chooses the primitive by the truck's side, fits it to the
goal, plans and hands it to control; control carries it out; then the return primitive brings
the bucket back. The autonomy does the load: this module sends one goal to the action
/excavator/load_truck (excavator_task's load_truck node), prints its feedback phase by phase, and
measures the load from what it hears on the wire, the simulator's ground truth included (the
task node reads none of it). Besides, it only calls the graph's public services.
"""
from dataclasses import dataclass
import math
from pathlib import Path
import threading
import time
from typing import Callable, Dict, List, Optional

from excavator_common.qos import LATCHED, reliable, SENSOR
from excavator_common.spin import in_executor
from excavator_common.timeutil import stamp_s
from excavator_description.kinematics import ExcavatorKinematics, JOINT_NAMES
from excavator_interfaces.action import LoadTruck
from excavator_interfaces.msg import (Clearance, ControlStatus, LoadGoal, PayloadStatus,
                                      TaskTrajectory)
from excavator_interfaces.srv import LearnFromBag, ListPrimitives, SetTruckPose
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
import numpy as np
from rclpy.action import ActionClient
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from .metrics import judge, LoadMetrics, Thresholds, tracking, yaw_of

RELIABLE = reliable(50)  # observations for the metrics: a deep queue, nothing lost
SIDES = ('left', 'right')


# The action's phases (LoadTruck.Feedback's PHASE_ constants) as the log's tags.
TAGS = {LoadTruck.Feedback.PHASE_PERCEIVE: 'perception', LoadTruck.Feedback.PHASE_LOAD: 'load',
        LoadTruck.Feedback.PHASE_DUMP: 'dump', LoadTruck.Feedback.PHASE_RETURN: 'return',
        LoadTruck.Feedback.PHASE_PASS_DONE: 'pass', LoadTruck.Feedback.PHASE_STOPPING: 'stop'}
# Why a goal failed (LoadTruck.Result's ERROR_ constants) as the metrics' failed step.
STEPS = {LoadTruck.Result.ERROR_INVALID_GOAL: 'task', LoadTruck.Result.ERROR_BUSY: 'task',
         LoadTruck.Result.ERROR_PERCEPTION: 'perception',
         LoadTruck.Result.ERROR_PLANNING: 'planning', LoadTruck.Result.ERROR_CONTROL: 'control',
         LoadTruck.Result.ERROR_CANCELED: 'control'}


@dataclass
class RunConfig:
    """Timeouts are sim time [s] unless they say wall. The load's own timings (the dump dwell,
    the return's pace and pitch, payload_kg) are the task node's (excavator_task's
    config/load_truck.yaml)."""

    goal_timeout: float = 20.0        # the task's wait for a fresh dump goal, and
    motion_timeout: float = 40.0      # for each motion: bound the wait for the result (with 30 s
    # more a pass); past it the goal is canceled
    settle_wait: float = 0.5          # after the return, before counting
    service_timeout: float = 30.0     # [s wall] for each service call, and for the action server
    record_states: bool = True        # keep /mujoco_sim/state for the video


class Observer:
    """Keeps what the run needs from the wire, thread-safe."""

    def __init__(self, node: Node, record_states: bool = True):
        self.lock = threading.Lock()
        self.now = 0.0
        self.joints: List[tuple] = []
        self.latest_joints: Optional[tuple] = None   # (sim time [s], joints [rad])
        self.states: List[np.ndarray] = []
        self.record_states = record_states
        self.status: Optional[ControlStatus] = None
        self.statuses: List[ControlStatus] = []
        self.goal: Optional[LoadGoal] = None
        self.payload: Optional[PayloadStatus] = None
        self.truck_true: Optional[PoseStamped] = None
        self.truck_est: Optional[PoseWithCovarianceStamped] = None
        self.trajectories: List[TaskTrajectory] = []
        self.clearance = {'bucket': math.inf, 'arm': math.inf, 'contacts': 0,
                          'obstacle': math.inf, 'obstacle_contacts': 0}
        self.recording = False
        node.create_subscription(Clock, '/clock', self._on_clock, 10)
        node.create_subscription(JointState, '/joint_states', self._on_joints, RELIABLE)
        node.create_subscription(ControlStatus, '/control/status', self._on_status, LATCHED)
        node.create_subscription(LoadGoal, '/truck/load_goal', self._set('goal'), LATCHED)
        node.create_subscription(PayloadStatus, '/sim/payload', self._set('payload'), RELIABLE)
        node.create_subscription(PoseStamped, '/sim/truck_pose', self._set('truck_true'),
                                 LATCHED)
        node.create_subscription(PoseWithCovarianceStamped, '/truck/pose',
                                 self._set('truck_est'), LATCHED)
        node.create_subscription(Clearance, '/sim/clearance', self._on_clearance, RELIABLE)
        node.create_subscription(TaskTrajectory, '/control/task_trajectory', self._on_traj,
                                 RELIABLE)
        node.create_subscription(Float64MultiArray, '/mujoco_sim/state', self._on_state,
                                 SENSOR)

    def _set(self, attr: str) -> Callable:
        def callback(msg) -> None:
            with self.lock:
                setattr(self, attr, msg)
        return callback

    def _on_clock(self, msg: Clock) -> None:
        with self.lock:
            self.now = stamp_s(msg.clock)

    def _on_joints(self, msg: JointState) -> None:
        try:
            idx = [list(msg.name).index(j) for j in JOINT_NAMES]
        except ValueError:
            return
        sample = (stamp_s(msg.header.stamp), np.asarray(msg.position)[idx])
        with self.lock:
            self.latest_joints = sample
            if self.recording:
                self.joints.append(sample)

    def _on_state(self, msg: Float64MultiArray) -> None:
        if self.recording and self.record_states:
            with self.lock:
                self.states.append(np.asarray(msg.data, dtype=float))

    def _on_status(self, msg: ControlStatus) -> None:
        with self.lock:
            self.status = msg
            if self.recording:
                self.statuses.append(msg)

    def _on_traj(self, msg: TaskTrajectory) -> None:
        if self.recording:
            with self.lock:
                self.trajectories.append(msg)

    def _on_clearance(self, msg: Clearance) -> None:
        if not self.recording:
            return
        with self.lock:
            c = self.clearance
            c['bucket'] = min(c['bucket'], msg.bucket_truck)
            c['arm'] = min(c['arm'], msg.arm_truck)
            c['contacts'] = max(c['contacts'], msg.machine_truck_contacts)
            c['obstacle'] = min(c['obstacle'], msg.machine_obstacle)
            c['obstacle_contacts'] = max(c['obstacle_contacts'], msg.machine_obstacle_contacts)

    def start(self) -> None:
        with self.lock:
            self.joints, self.states, self.statuses, self.trajectories = [], [], [], []
            self.clearance = {'bucket': math.inf, 'arm': math.inf, 'contacts': 0,
                              'obstacle': math.inf, 'obstacle_contacts': 0}
            self.recording = True

    def stop(self) -> None:
        self.recording = False


class LoadRunner:
    """Runs loads through the graph's services; reports phase by phase."""

    def __init__(self, node: Node, config: Optional[RunConfig] = None,
                 thresholds: Optional[Thresholds] = None,
                 log: Callable[[str], None] = print):
        self.node = node
        self.config = config or RunConfig()
        self.thresholds = thresholds or Thresholds()
        self.log = log
        self.kin = ExcavatorKinematics()
        self.obs = Observer(node, self.config.record_states)
        self._clients: Dict[str, object] = {}
        self.action = ActionClient(node, LoadTruck, '/excavator/load_truck')
        self._feedback: List = []  # LoadTruck.Feedback, from the executor's thread
        self._settled = 0.0  # [s] sim time the last reset (and the truck's move) was done
        self.result = None         # the last goal's LoadTruck.Result

    # --- plumbing ---------------------------------------------------------------------------
    def call(self, srv_type, name: str, request):
        client = self._clients.get(name)
        if client is None:
            client = self._clients[name] = self.node.create_client(srv_type, name)
        if not client.wait_for_service(timeout_sec=self.config.service_timeout):
            raise RuntimeError(f'service {name} is not available')
        result = client.call(request, timeout_sec=self.config.service_timeout)
        if result is None:
            raise RuntimeError(f'service {name} did not answer in '
                               f'{self.config.service_timeout:.0f} s')
        return result

    def sim_now(self) -> float:
        with self.obs.lock:
            return self.obs.now

    def wait_sim(self, predicate: Callable[[], bool], sim_timeout: float,
                 wall_timeout: float = 600.0) -> bool:
        """Wait until predicate() or sim_timeout [s of sim time] passes."""
        start = self.sim_now()
        deadline = time.monotonic() + wall_timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            if self.sim_now() - start > sim_timeout:
                return False
            time.sleep(0.02)
        return False

    # --- the library ------------------------------------------------------------------------
    def ensure_library(self, loads: Dict[str, Path],
                       returns: Optional[Dict[str, Optional[Path]]] = None) -> List[str]:
        """Learn load_<side> and return_<side> from the demonstration bags when missing.

        loads: side -> the load demonstration; returns: side -> the return demonstration, or
        None (or a bag that is not there) to learn the return from the load played backwards.
        """
        have = set(self.call(ListPrimitives, '/dmp_planner/list_primitives',
                             ListPrimitives.Request()).names)
        returns = returns or {}
        learned = []
        for side, bag in loads.items():
            back = returns.get(side)
            if back is not None and not (Path(back) / 'metadata.yaml').is_file():
                self.log(f'[library] no return demonstration at {back}: return_{side} will be '
                         f'the load demonstration played backwards')
                back = None
            sources = ((f'load_{side}', bag, False),
                       (f'return_{side}', back if back is not None else bag, back is None))
            for name, path, reverse in sources:
                if name in have:
                    continue
                res = self.call(LearnFromBag, '/dmp_planner/learn_from_bag', LearnFromBag.Request(
                    bag_path=str(path), name=name, topic='', reverse=reverse))
                if not res.success:
                    raise RuntimeError(f'cannot learn {name}: {res.message}')
                self.log(f'[library] {res.message}')
                learned.append(name)
        return learned

    # --- the sim (for evaluations) ----------------------------------------------------------
    def reset(self, truck=None) -> None:
        before = self.sim_now()
        res = self.call(Trigger, '/mujoco_sim/reset', Trigger.Request())
        if not res.success:
            raise RuntimeError(f'reset failed: {res.message}')
        # Until /clock shows the new time base, "now" would still be the old run's.
        deadline = time.monotonic() + self.config.service_timeout
        while self.sim_now() >= before > 0.5 and time.monotonic() < deadline:
            time.sleep(0.01)
        if truck is not None:
            req = SetTruckPose.Request()
            req.pose.position.x, req.pose.position.y = float(truck[0]), float(truck[1])
            req.pose.orientation.w = math.cos(truck[2] / 2.0)
            req.pose.orientation.z = math.sin(truck[2] / 2.0)
            res = self.call(SetTruckPose, '/mujoco_sim/set_truck_pose', req)
            if not res.success:
                raise RuntimeError(f'set_truck_pose refused: {res.message}')
            # The truck glides there (truck_move_time): the load begins once it has arrived.

            def arrived() -> bool:
                p = self.obs.truck_true
                if p is None:
                    return False
                p = p.pose
                yaw = yaw_of(p.orientation.w, p.orientation.z)
                return (math.hypot(p.position.x - truck[0], p.position.y - truck[1]) < 1e-3
                        and abs(math.remainder(yaw - truck[2], 2.0 * math.pi)) < 1e-3)
            if not self.wait_sim(arrived, 10.0):
                raise RuntimeError(f'the truck did not arrive at {list(truck)} within 10 s of '
                                   'sim time (/sim/truck_pose)')
        # A dump goal stamped before this is of the world before (the old truck pose).
        self._settled = self.sim_now()

    # --- one load: a LoadTruck goal ---------------------------------------------------------
    def _on_feedback(self, msg) -> None:
        with self.obs.lock:
            self._feedback.append(msg.feedback)

    @staticmethod
    def _wait_future(future, wall_timeout: float) -> bool:
        deadline = time.monotonic() + wall_timeout
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.01)
        return future.done()

    def run(self, primitive: str = '', passes: int = 1) -> LoadMetrics:
        """One goal of `passes` passes (perceive, load, dump, return); measure it."""
        cfg = self.config
        m = LoadMetrics()
        obs = self.obs
        self.result = None
        if not self.action.wait_for_server(timeout_sec=cfg.service_timeout):
            m.failed_step = 'task'
            m.reasons.append('the action /excavator/load_truck is not available: is the task '
                             'node running (scripts/start_task.sh)?')
            return self._finish(m)
        with obs.lock:
            self._feedback = []
        obs.start()
        # (in_executor: rclpy's action client drops an answer that comes too quickly)
        sent = in_executor(self.node, self.action.send_goal_async,
                           LoadTruck.Goal(passes=passes, primitive=primitive),
                           feedback_callback=self._on_feedback)
        if not self._wait_future(sent, cfg.service_timeout) or not sent.result().accepted:
            m.failed_step = 'task'
            m.reasons.append('the action /excavator/load_truck did not accept the goal')
            return self._finish(m)
        handle = sent.result()
        done = in_executor(self.node, handle.get_result_async)
        # Bounded in sim time by the task's own timeouts, and 30 s more a pass.
        bound = cfg.goal_timeout + passes * (2.0 * cfg.motion_timeout + 30.0)
        seen = {'perceived': None, 'load_end': None, 'text': None, 'protective': 0}
        try:
            finished = self.wait_sim(lambda: self._show(seen) or done.done(), bound)
        except KeyboardInterrupt:
            in_executor(self.node, handle.cancel_goal_async)
            raise
        if not finished:
            self.log(f'[task] no result within {bound:.0f} s of sim time: canceling the goal')
            in_executor(self.node, handle.cancel_goal_async)
            self._wait_future(done, cfg.service_timeout)
        self._show(seen)
        if not done.done():
            m.failed_step = 'task'
            m.reasons.append(f'no result from /excavator/load_truck within {bound:.0f} s of sim '
                             'time')
            return self._finish(m)
        res = self.result = done.result().result
        m.task = {'success': bool(res.success), 'error_code': int(res.error_code),
                  'message': res.message, 'passes': int(res.passes),
                  'bed_mass_kg': float(res.bed_mass_kg),
                  'cycle_times': [float(v) for v in res.cycle_times],
                  'cycle_bounds': [float(v) for v in res.cycle_bounds],
                  'load_times': [float(v) for v in res.load_times],
                  'tracking_rms': float(res.tracking_rms),
                  'tracking_max': float(res.tracking_max), 'final_error': float(res.final_error)}
        m.protective_stops = seen['protective']
        perceived = seen['perceived']
        if perceived is not None:
            m.side = perceived.side
        if res.primitive:
            m.primitive = res.primitive
            m.goal = list(res.goal)
        if res.load_times:
            m.load_time = float(res.load_times[0])
        if res.cycle_times:
            m.cycle_time_s = float(res.cycle_times[0])
        if res.cycle_bounds:
            m.cycle_bound_s = float(res.cycle_bounds[0])
        if seen['load_end'] is not None and m.primitive:
            pivot = self.kin.fk(seen['load_end'])[:3]
            m.final_error = float(np.linalg.norm(pivot - np.asarray(m.goal[:3])))
        if not res.success:
            m.failed_step = STEPS.get(res.error_code, 'task')
            m.reasons.append(f'load_truck: {res.message}')
        elif perceived is not None and \
                np.linalg.norm(np.asarray(res.goal[:3]) - np.asarray(perceived.goal[:3])) > 0.1:
            # The planner planned to another goal than the one perceived here (it had an older
            # one): say so, it is a failure of the run, not of the motion.
            m.reasons.append(f'the planner used the goal {np.round(res.goal, 3).tolist()}, not '
                             f'the perceived {np.round(perceived.goal, 3).tolist()}')
            m.failed_step = 'planning'
        self.log(f'[task] {"succeeded" if res.success else "failed"}: {res.message}')
        t_end = self.sim_now()
        self.wait_sim(lambda: self.sim_now() - t_end >= cfg.settle_wait, cfg.settle_wait + 5.0)
        return self._finish(m)

    def _show(self, seen: Dict) -> bool:
        """Print the feedback that came, tagged by its phase (a line per new text), and keep
        what the metrics need at the changes of phase. Returns False, for wait_sim."""
        with self.obs.lock:
            news, self._feedback = self._feedback, []
            goal, payload = self.obs.goal, self.obs.payload
            joints = self.obs.latest_joints
        for fb in news:
            if fb.phase == LoadTruck.Feedback.PHASE_LOAD and seen['perceived'] is None and \
                    goal is not None and stamp_s(goal.header.stamp) >= self._settled:
                # The dump goal perception gave the task (one from before the reset that this
                # node has not replaced yet, on a busy machine, is not it: wait for the next).
                seen['perceived'] = goal
            if fb.text == seen['text']:
                continue
            seen['text'] = fb.text
            seen['protective'] += 'stopped by the protective field' in fb.text
            self.log(f'[{TAGS.get(fb.phase, fb.phase_name)}] {fb.text}')
            if fb.phase == LoadTruck.Feedback.PHASE_DUMP and seen['load_end'] is None:
                seen['load_end'] = joints[1] if joints is not None else None
            elif fb.phase == LoadTruck.Feedback.PHASE_RETURN and fb.text.startswith('dumped') \
                    and payload is not None:
                left = payload.in_bucket
                self.log('[dump] the bucket is empty (/sim/payload)' if left == 0 else
                         f'[dump] {left} particles still in the bucket after the dwell')
        return False

    def _pivot_error(self, goal: np.ndarray) -> float:
        with self.obs.lock:
            last = self.obs.joints[-1][1] if self.obs.joints else None
        if last is None:
            return math.nan
        return float(np.linalg.norm(self.kin.fk(last)[:3] - goal[:3]))

    def _finish(self, m: LoadMetrics) -> LoadMetrics:
        obs = self.obs
        obs.stop()
        with obs.lock:
            joints = list(obs.joints)
            trajs = list(obs.trajectories)
            statuses = list(obs.statuses)
            payload, clearance = obs.payload, dict(obs.clearance)
            true, est = obs.truck_true, obs.truck_est
        if true is not None:
            p = true.pose
            m.truck_true = [p.position.x, p.position.y, yaw_of(p.orientation.w, p.orientation.z)]
        if est is not None:
            p = est.pose.pose
            m.truck_estimate = [p.position.x, p.position.y,
                                yaw_of(p.orientation.w, p.orientation.z)]
        if payload is not None and payload.total:
            m.delivered = payload.in_truck / payload.total
            m.spilled = payload.spilled / payload.total
        m.least_clearance = clearance['bucket']
        m.least_arm_clearance = clearance['arm']
        m.max_contacts = clearance['contacts']
        m.least_obstacle_clearance = clearance['obstacle']
        m.obstacle_contacts = clearance['obstacle_contacts']
        if joints and trajs:
            times = np.array([j[0] for j in joints])
            task = self.kin.fk_batch(np.vstack([j[1] for j in joints]))
            errs, pitch, n_all = [], [], 0
            for traj in trajs:
                start = self._execution_start(traj, statuses)
                if start is None:
                    continue   # refused by control: nothing of it ran
                n = len(traj.time_from_start)
                t = np.asarray(traj.time_from_start)
                pos = np.asarray(traj.positions).reshape(n, 4)
                tr = tracking(start, t, pos, times, task)
                if tr['n']:
                    errs.append(tr['rms'] ** 2 * tr['n'])
                    pitch.append(tr['pitch_rms'] ** 2 * tr['n'])
                    n_all += tr['n']
                    m.tracking_max = max(tr['max'], 0.0 if math.isnan(m.tracking_max)
                                         else m.tracking_max)
            if n_all:
                m.tracking_rms = math.sqrt(sum(errs) / n_all)
                m.pitch_rms = math.sqrt(sum(pitch) / n_all)
        if not m.reasons:
            judge(m, self.thresholds)
        else:
            m.success = False
        return m

    @staticmethod
    def _execution_start(traj: TaskTrajectory,
                         statuses: List[ControlStatus]) -> Optional[float]:
        """Sim time when control started the trajectory, from its first EXECUTING status;
        None if control never executed it."""
        duration = traj.time_from_start[-1] if len(traj.time_from_start) else 0.0
        for st in statuses:
            if st.trajectory_stamp == traj.header.stamp and st.code == ControlStatus.EXECUTING:
                return stamp_s(st.header.stamp) - st.progress * duration
        return None

    def executed_path(self) -> np.ndarray:
        with self.obs.lock:
            joints = [j[1] for j in self.obs.joints]
        return self.kin.fk_batch(np.vstack(joints)) if joints else np.zeros((0, 4))

    def planned_paths(self) -> List[np.ndarray]:
        with self.obs.lock:
            trajs = list(self.obs.trajectories)
        return [np.asarray(t.positions).reshape(len(t.time_from_start), 4) for t in trajs]
