"""One autonomous truck load over the running graph, observed and measured.

The steps are the paper's (section 4.4): the library holds primitives learned from operator
demonstrations (learned here from the shipped bags when missing); perception finds the truck and
publishes the dump goal; plan_load chooses the primitive by the truck's side, fits it to the
goal, plans and hands it to control; control carries it out; then the return primitive brings
the bucket back. This module only calls the graph's public services and listens to its topics.
"""
from dataclasses import dataclass
import math
from pathlib import Path
import threading
import time
from typing import Callable, Dict, List, Optional

from excavator_common.qos import LATCHED, reliable, SENSOR
from excavator_common.timeutil import stamp_s
from excavator_description.kinematics import ExcavatorKinematics, JOINT_NAMES
from excavator_interfaces.msg import (Clearance, ControlStatus, LoadGoal, PayloadStatus,
                                      TaskTrajectory)
from excavator_interfaces.srv import LearnFromBag, ListPrimitives, PlanLoad, SetTruckPose
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
import numpy as np
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from .metrics import judge, LoadMetrics, Thresholds, tracking, yaw_of

RELIABLE = reliable(50)  # observations for the metrics: a deep queue, nothing lost
SIDES = ('left', 'right')


@dataclass
class RunConfig:
    """Timeouts are sim time [s] unless they say wall."""

    goal_timeout: float = 20.0        # wait for a fresh load goal
    goal_fresh: float = 1.0           # a goal counts as fresh within this of now
    goal_settle: float = 0.5          # and only from data this long after the load was asked
    # for (after a reset and a truck move: the first goals may still see the truck where it was)
    motion_timeout: float = 40.0      # a motion must be done within this
    dump_wait: float = 2.0            # after the load motion: at most this long for the bucket
    # to empty (the return starts as soon as /sim/payload counts none in it)
    return_time_scale: float = 0.8    # the return's duration over its demonstration's: the bucket
    # is empty, so the turret can swing faster (the planner slows it where the limits need it)
    return_pitch: float = 2.2         # [rad] q at the end of the return: the bucket opened for
    # the next cut (the pivot goes back to where the load started; the load starts curled)
    settle_wait: float = 0.5          # after the return, before counting
    service_timeout: float = 30.0     # [s wall] for each service call
    record_states: bool = True        # keep /mujoco_sim/state for the video
    full_payload_kg: float = 1600.0   # [kg] control's feed-forward payload for the load; 0 after
    # the dump (joint_controller's payload_kg), so that the return is planned and fed forward
    # with an empty bucket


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
        self.clearance = {'bucket': math.inf, 'arm': math.inf, 'contacts': 0}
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

    def start(self) -> None:
        with self.lock:
            self.joints, self.states, self.statuses, self.trajectories = [], [], [], []
            self.clearance = {'bucket': math.inf, 'arm': math.inf, 'contacts': 0}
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

    def set_payload(self, kg: float) -> None:
        """Tell control's feed-forward what is in the bucket [kg] (joint_controller payload_kg)."""
        req = SetParameters.Request(parameters=[Parameter(
            name='payload_kg', value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                    double_value=float(kg)))])
        res = self.call(SetParameters, '/joint_controller/set_parameters', req)
        if not res.results or not res.results[0].successful:
            why = res.results[0].reason if res.results else 'no answer'
            raise RuntimeError(f'control refused payload_kg {kg}: {why}')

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

    # --- one load ---------------------------------------------------------------------------
    def _wait_motion(self, traj_stamp, timeout: float) -> ControlStatus:
        """Wait for control's final word on one trajectory."""
        final = ('done', 'rejected', 'watchdog', 'estop')
        result = {}

        def finished() -> bool:
            with self.obs.lock:
                st = self.obs.status
            if st is not None and st.trajectory_stamp == traj_stamp and st.state in final:
                result['status'] = st
                return True
            return False
        self.wait_sim(finished, timeout)
        return result.get('status')

    def _execute(self, label: str, request: PlanLoad.Request, metrics: LoadMetrics):
        """plan_load with execute, then wait until control reports the motion done."""
        res = self.call(PlanLoad, '/dmp_planner/plan_load', request)
        if not res.success:
            metrics.failed_step = metrics.failed_step or 'planning'
            metrics.reasons.append(f'{label}: {res.message}')
            return None
        self.log(f'[{label}] {res.message}')
        t0 = self.sim_now()
        status = self._wait_motion(res.trajectory.header.stamp, self.config.motion_timeout)
        if status is None or status.state != 'done':
            metrics.failed_step = metrics.failed_step or 'control'
            why = status.message if status else f'not done within {self.config.motion_timeout} s'
            metrics.reasons.append(f'{label}: control: {why}')
            return None
        self.log(f'[{label}] done in {self.sim_now() - t0:.2f} s of sim time: {status.message}')
        return res

    def run(self, primitive: str = '') -> LoadMetrics:
        """One load: perceive, plan, execute, dump, return; measure it."""
        cfg = self.config
        m = LoadMetrics()
        obs = self.obs
        self.log('[perception] waiting for a fresh load goal on /truck/load_goal')
        asked = self.sim_now()

        def fresh_goal() -> bool:
            with obs.lock:
                g, now = obs.goal, obs.now
            if g is None:
                return False
            stamp = stamp_s(g.header.stamp)
            # Stamps after now come from before a reset of the sim: not fresh. Stamps before
            # asked + goal_settle may come from scans of the truck before it was moved.
            return stamp >= asked + cfg.goal_settle and 0.0 <= now - stamp <= cfg.goal_fresh
        if not self.wait_sim(fresh_goal, cfg.goal_timeout):
            m.failed_step = 'perception'
            m.reasons.append(f'no fresh load goal within {cfg.goal_timeout:.0f} s of sim time: '
                             "is the truck in the lasers' view and within reach?")
            return self._finish(m)
        with obs.lock:
            goal = obs.goal
        m.side, m.goal = goal.side, list(goal.goal)
        self.log(f'[perception] truck on the {goal.side}; dump goal '
                 f'{np.round(goal.goal, 3).tolist()}')
        joints_now = self._current_joints()
        if joints_now is None:
            m.failed_step = 'control'
            m.reasons.append('no /joint_states within 10 s: is the simulator running?')
            return self._finish(m)
        home = self.kin.fk(joints_now)
        self.set_payload(cfg.full_payload_kg)
        obs.start()
        t_start = self.sim_now()
        req = PlanLoad.Request(primitive=primitive, execute=True)
        load = self._execute('load', req, m)
        if load is None:
            return self._finish(m, t_start)
        if np.linalg.norm(np.asarray(load.goal[:3]) - np.asarray(goal.goal[:3])) > 0.1:
            # The planner planned to another goal than the one perceived here (it had an older
            # one): say so, it is a failure of the run, not of the motion.
            m.reasons.append(f'the planner used the goal {np.round(load.goal, 3).tolist()}, not '
                             f'the perceived {np.round(goal.goal, 3).tolist()}')
            m.failed_step = 'planning'

        m.primitive = load.primitive
        m.load_time = self.sim_now() - t_start
        m.final_error = self._pivot_error(np.asarray(load.goal))
        t_dump = self.sim_now()

        def emptied() -> bool:
            with obs.lock:
                p = obs.payload
            return p is not None and stamp_s(p.header.stamp) >= t_dump and p.in_bucket == 0
        if self.wait_sim(emptied, cfg.dump_wait):
            self.log(f'[dump] the bucket is empty {self.sim_now() - t_dump:.2f} s after the '
                     'load motion')
        else:
            with obs.lock:
                left = obs.payload.in_bucket if obs.payload is not None else -1
            self.log(f'[dump] {left} particles still in the bucket after {cfg.dump_wait:.1f} s;'
                     ' returning anyway')
        self.set_payload(0.0)
        side = load.primitive.rsplit('_', 1)[-1] if '_' in load.primitive else m.side
        back_goal = np.asarray(home, dtype=float)
        back_goal[3] = cfg.return_pitch
        back = PlanLoad.Request(primitive=f'return_{side}', use_goal=True,
                                goal=back_goal, execute=True,
                                time_scale=cfg.return_time_scale, bucket_empty=True)
        ret = self._execute('return', back, m)
        if ret is not None:
            m.cycle_time = self.sim_now() - t_start
        t_end = self.sim_now()
        self.wait_sim(lambda: self.sim_now() - t_end >= cfg.settle_wait, cfg.settle_wait + 5.0)
        return self._finish(m, t_start)

    def _current_joints(self) -> Optional[np.ndarray]:
        """The newest joint state, waiting up to 10 s of wall time for one (from the observer's
        subscription: creating one here would race the executor's thread)."""
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            with self.obs.lock:
                latest = self.obs.latest_joints
            if latest is not None and abs(latest[0] - self.sim_now()) < 0.5:
                return latest[1]
            time.sleep(0.01)
        return None

    def _pivot_error(self, goal: np.ndarray) -> float:
        with self.obs.lock:
            last = self.obs.joints[-1][1] if self.obs.joints else None
        if last is None:
            return math.nan
        return float(np.linalg.norm(self.kin.fk(last)[:3] - goal[:3]))

    def _finish(self, m: LoadMetrics, t_start: Optional[float] = None) -> LoadMetrics:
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
        """Sim time when control started the trajectory, from its first 'executing' status;
        None if control never executed it."""
        duration = traj.time_from_start[-1] if len(traj.time_from_start) else 0.0
        for st in statuses:
            if st.trajectory_stamp == traj.header.stamp and st.state == 'executing':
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
