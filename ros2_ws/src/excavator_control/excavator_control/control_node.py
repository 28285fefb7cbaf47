"""Control: the trajectory follower and the joint controller, two nodes in one process.

    ros2_ws/install/excavator_control/lib/excavator_control/control_node --ros-args \
        --params-file .../share/excavator_control/config/control.yaml

Only wiring is here: subscriptions, timers, the e-stop and stop services, publishing, parameters
and the worker thread that checks plans. Who commands the arm (plan, teleop, e-stop, stop,
watchdog, hold) is decided in supervisor.py, the checks of a plan are follower.py's, the control
law pid.py's. docs/CONTROL.md explains the design: the two nodes, the states, the order of who
has the arm, the faults and the limits. The parameters' values are in config/control.yaml
(defaults.py).
"""
import dataclasses
import queue
import threading
import time
from typing import Callable, List, Optional

from builtin_interfaces.msg import Time
from excavator_common.diagnostics import Diagnostics, expected_rate
from excavator_common.health import OK, Status as Health, WARN
from excavator_common.params import declare, length_check, Param
from excavator_common.qos import LATCHED, NEWEST, RELIABLE
from excavator_common.spin import spin
from excavator_common.timeutil import now_s, stamp_s
from excavator_description.kinematics import ExcavatorKinematics
from excavator_interfaces.msg import ControlStatus, Obstacles, TaskTrajectory, TeleopCommand
import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool, Trigger

from .defaults import Defaults
from .follower import FollowerConfig, validate, Validation
from .pid import FeedForward, gain_problem, PidGains
from .protective import FieldConfig, Obstacle, poses_ahead, ProtectiveField, silence
from .supervisor import Note, Output, STATES, Status, Supervisor, SupervisorConfig
from .teleop_reference import TeleopConfig


def _gain_check(name: str):
    return lambda value: gain_problem(name, value)


def _accel_check(value) -> Optional[str]:
    if len(value) != 4:
        return f'expected 4 values, one per joint, got {len(value)}'
    if any(not v > 0.0 for v in value):
        return f'every acceleration limit must be > 0 [rad/s^2], got {list(value)}'
    return None


TELEOP_PARAMS = {  # parameter name: TeleopConfig field
    'teleop_deadman_timeout': 'deadman_timeout', 'teleop_speed_fraction': 'speed_fraction',
    'teleop_task_speed_limit': 'task_speed_limit',
    'teleop_pitch_rate_limit': 'pitch_rate_limit', 'teleop_accel_limit': 'accel_limit',
    'teleop_limit_margin': 'limit_margin', 'teleop_max_lead': 'max_lead'}
SUPERVISOR_PARAMS = ('watchdog_timeout', 'estop_stop_time', 'estop_rest_speed', 'settle_window')
FIELD_PARAMS = {'field_stop_time': 'stop_time', 'field_reaction_time': 'reaction_time',
                'field_margin': 'margin', 'field_clear_time': 'clear_time',
                'field_stale_time': 'stale_time'}
GAINS = ('kp', 'ki', 'kd', 'i_limit')
# The supervisor's states as ControlStatus constants (the same names, in capitals).
STATE_CODES = {state: getattr(ControlStatus, state.upper()) for state in STATES}


def log_notes(logger, notes: List[Note]) -> None:
    """The supervisor's lines in a node's log (one call site per severity: rclpy wants that)."""
    for note in notes:
        if note.level == 'error':
            logger.error(note.text)
        elif note.level == 'warning' and note.throttle:
            logger.warning(note.text, throttle_duration_sec=2.0)
        elif note.level == 'warning':
            logger.warning(note.text)
        else:
            logger.info(note.text)


class JointControllerNode(Node):
    """Feed-forward + PID on each joint state, as the Supervisor decides; the e-stop service."""

    def __init__(self):
        super().__init__('joint_controller')
        d = Defaults('joint_controller')
        p = declare(self, [
            Param('kp', d.numbers('kp', 4), 'proportional gains, joint order swing, boom, '
                  'stick, bucket', 'N*m/rad', check=_gain_check('kp')),
            Param('ki', d.numbers('ki', 4), 'integral gains', 'N*m/(rad*s)',
                  check=_gain_check('ki')),
            Param('kd', d.numbers('kd', 4), 'derivative gains on the velocity error',
                  'N*m*s/rad', check=_gain_check('kd')),
            Param('i_limit', d.numbers('i_limit', 4), 'largest torque the integrator may '
                  'hold, per joint', 'N*m', check=_gain_check('i_limit')),
            Param('payload_kg', d.number('payload_kg'), 'mass in the bucket for the gravity '
                  'and inertia feed-forward (1600: a full bucket)', 'kg', 0.0, 5000.0),
            Param('watchdog_timeout', d.number('watchdog_timeout'), 'sim time without a fresh '
                  'joint state before the motion stops', 's', 0.02, 5.0),
            Param('estop_stop_time', d.number('estop_stop_time'), 'after an emergency stop, '
                  'the longest sim time the controller damps the arm to rest before it stops '
                  'commanding', 's', 0.0, 5.0),
            Param('estop_rest_speed', d.number('estop_rest_speed'), 'joint speed under which '
                  'the arm counts as at rest after an emergency stop', 'rad/s', 0.0, 1.0),
            Param('settle_window', d.number('settle_window'), 'at start-up and when joint states '
                  'come back, the sim time every joint must stay within estop_rest_speed times '
                  'this before the arm is held; nothing is commanded (the brakes hold) until '
                  'then', 's', 0.02, 5.0),
            Param('joint_names', d.strings('joint_names'), 'the joints in command order (as in '
                  'the model)', read_only=True, check=length_check(4)),
            Param('teleop_deadman_timeout', d.number('teleop_deadman_timeout'), 'sim time '
                  'without a teleop command before the arm comes to rest and holds', 's', 0.01,
                  10.0),
            Param('teleop_speed_fraction', d.number('teleop_speed_fraction'), 'share of the '
                  "model's joint velocity limits teleop may use", '', 0.01, 1.0),
            Param('teleop_task_speed_limit', d.number('teleop_task_speed_limit'), 'largest '
                  'bucket pivot speed in task-space teleop', 'm/s', 0.01, 10.0),
            Param('teleop_pitch_rate_limit', d.number('teleop_pitch_rate_limit'), 'largest '
                  'bucket pitch rate in task-space teleop', 'rad/s', 0.01, 10.0),
            Param('teleop_accel_limit', d.numbers('teleop_accel_limit', 4), 'largest joint '
                  'accelerations of the teleop reference, joint order', 'rad/s^2',
                  check=_accel_check),
            Param('teleop_limit_margin', d.number('teleop_limit_margin'), 'the teleop '
                  'reference stops this far inside the joint limits', 'rad', 0.0, 0.5),
            Param('teleop_max_lead', d.number('teleop_max_lead'), 'largest lead of the teleop '
                  'reference over the measured joints', 'rad', 0.001, 1.0),
            expected_rate('expected_joint_state_rate', d.number('expected_joint_state_rate'),
                          '/joint_states'),
            Param('step_latency_warn', d.number('step_latency_warn'), 'control step time (wall, '
                  'joint state in to command out) whose p95 above this warns on /diagnostics, '
                  'above 4 times it errs', 's', 0.0001, 1.0),
            Param('use_protective_field', d.flag('use_protective_field'), 'stop a running plan '
                  'when a perceived obstacle (perception/obstacles) enters the field it sweeps '
                  'in the reaction and stopping time', read_only=True),
            Param('field_stop_time', d.number('field_stop_time'), "the arm's stopping time from "
                  'full swing speed with a full bucket', 's', 0.0, 10.0),
            Param('field_reaction_time', d.number('field_reaction_time'), "perception's latency "
                  "plus the field check's", 's', 0.0, 5.0),
            Param('field_margin', d.number('field_margin'), 'least distance between the machine '
                  'and an obstacle in the field', 'm', 0.0, 5.0),
            Param('field_clear_time', d.number('field_clear_time'), 'sim time the field must be '
                  'clear before a protective stop ends', 's', 0.0, 60.0),
            Param('field_stale_time', d.number('field_stale_time'), 'sim time without '
                  'perception/obstacles while a plan runs before a protective stop (the field '
                  'is blind; armed by the first message)', 's', 0.05, 10.0),
        ])
        self.kin = ExcavatorKinematics()
        if list(p['joint_names']) != list(self.kin.joint_names):
            raise ValueError(f"joint_names must be the model's {list(self.kin.joint_names)}, "
                             f'got {list(p["joint_names"])}')
        self.joint_names = list(self.kin.joint_names)
        self.gains = {name: list(p[name]) for name in GAINS}
        self.supervisor = Supervisor(
            self.kin, PidGains.from_lists(**self.gains), p['payload_kg'],
            TeleopConfig(**{field: (list(p[name]) if name == 'teleop_accel_limit' else p[name])
                            for name, field in TELEOP_PARAMS.items()}),
            SupervisorConfig(**{name: p[name] for name in SUPERVISOR_PARAMS}))
        self.add_post_set_parameters_callback(self._on_params_applied)
        self.on_status: Optional[Callable[[Status], None]] = None  # the follower publishes
        self._index: Optional[List[int]] = None
        self._index_names: List[str] = []

        self.diag = Diagnostics(self)
        self.joint_rate = self.diag.rate('joint_states rate', p['expected_joint_state_rate'])
        self.step_latency = self.diag.latency('control step latency', p['step_latency_warn'],
                                              4.0 * p['step_latency_warn'])
        self.ignored = self.diag.drops('inputs ignored', word='ignored')
        self.failures = self.diag.drops('control steps failed', warn=1, error=1,
                                        word='failed')
        self.diag.add(self._supervisor_health)
        self.cmd_pub = self.create_publisher(Float64MultiArray, 'effort_controller/commands',
                                             RELIABLE)
        self.create_subscription(JointState, 'joint_states', self._on_joint_state, NEWEST)
        self.create_service(SetBool, 'control/emergency_stop', self._on_estop)
        self.create_service(Trigger, 'control/stop', self._on_stop)
        self.create_subscription(TeleopCommand, 'teleop/command', self._on_teleop, RELIABLE)
        self.create_timer(0.02, self._check_watchdog)  # 50 Hz of sim time
        # The protective field: checked in a thread of its own (a few ms a check), the verdict
        # handed back to this executor's thread, which alone touches the supervisor.
        self.field: Optional[ProtectiveField] = None
        self._field_job = None              # (obstacles, poses, times, now) to check
        self._field_verdict = None          # (trip or None, now) checked
        self._field_clear_since: Optional[float] = None
        self._obstacles_heard: Optional[float] = None  # [s] sim time of the newest message
        self._field_cv = threading.Condition()
        self._field_stop = threading.Event()
        if p['use_protective_field']:
            self.field = ProtectiveField(FieldConfig(**{f: p[n] for n, f in
                                                        FIELD_PARAMS.items()}))
            self._field_ready = self.create_guard_condition(self._on_field_checked)
            self._field_thread = threading.Thread(target=self._field_work,
                                                  name='protective_field', daemon=True)
            self.create_subscription(Obstacles, 'perception/obstacles', self._on_obstacles,
                                     NEWEST)
        if not self.get_parameter('use_sim_time').value:
            self.get_logger().warning(
                'use_sim_time is false: joint states stamped in sim time will look stale and '
                'nothing will be commanded; start with the params file (scripts/'
                'start_control.sh) or -p use_sim_time:=true')
        self.get_logger().info(
            f'joint controller: kp {self.gains["kp"]}, ki {self.gains["ki"]}, kd '
            f'{self.gains["kd"]}, payload {p["payload_kg"]:g} kg, watchdog '
            f'{p["watchdog_timeout"]:g} s; waiting for joint_states')

    # --- parameters -----------------------------------------------------------------------------
    def _on_params_applied(self, changes) -> None:
        """Apply values that passed the checks in params.declare."""
        sup = self.supervisor
        gains_changed = False
        for change in changes:
            if change.name in self.gains:
                self.gains[change.name] = list(change.value)
                gains_changed = True
            elif change.name == 'payload_kg':
                sup.control.feed_forward.set_payload(change.value)
            elif change.name in SUPERVISOR_PARAMS:
                setattr(sup.config, change.name, float(change.value))
            elif change.name in FIELD_PARAMS and self.field is not None:
                setattr(self.field.config, FIELD_PARAMS[change.name], float(change.value))
            elif change.name in TELEOP_PARAMS:
                value = change.value
                value = [float(v) for v in value] if change.name == 'teleop_accel_limit' \
                    else float(value)
                setattr(sup.teleop.config, TELEOP_PARAMS[change.name], value)
        if gains_changed:
            sup.control.pid.set_gains(PidGains.from_lists(**self.gains))
            self.get_logger().info(f'new gains: kp {self.gains["kp"]}, ki {self.gains["ki"]}, '
                                   f'kd {self.gains["kd"]}, i_limit {self.gains["i_limit"]}')

    def _supervisor_health(self, now: float) -> Health:
        """The supervisor's state on /diagnostics: a fault stop (watchdog, emergency stop)
        warns; every other state is OK."""
        status = self.supervisor.status
        level = WARN if status.state in ('watchdog', 'estop', 'protective') else OK
        return Health(level, 'supervisor', f'{status.state}: {status.message}',
                      {'state': status.state})

    # --- the supervisor's results ---------------------------------------------------------------
    def now(self) -> float:
        """Sim time now [s]."""
        return now_s(self.get_clock())

    def apply(self, out: Output, logger=None) -> None:
        """Send the supervisor's command, log its lines, publish its statuses in order."""
        if out.command is not None:
            msg = Float64MultiArray()
            msg.data = out.command.tolist()
            self.cmd_pub.publish(msg)
        log_notes(logger or self.get_logger(), out.notes)
        if self.on_status is not None:
            for status in out.statuses:
                self.on_status(status)

    # --- inputs ---------------------------------------------------------------------------------
    def _joint_index(self, names: List[str]) -> Optional[List[int]]:
        if names != self._index_names:
            self._index_names = list(names)
            try:
                self._index = [names.index(j) for j in self.joint_names]
            except ValueError:
                self._index = None
        return self._index

    def _on_joint_state(self, msg: JointState) -> None:
        try:
            index = self._joint_index(list(msg.name))
            if index is None or len(msg.position) != len(msg.name):
                self.ignored.add(f'joint_states with names {list(msg.name)} and '
                                 f'{len(msg.position)} positions')
                self.get_logger().warning(
                    f'joint_states ignored: it must name {self.joint_names} with a position '
                    f'each; got names {list(msg.name)} and {len(msg.position)} positions',
                    throttle_duration_sec=2.0)
                return
            began = time.monotonic()
            t = stamp_s(msg.header.stamp)
            self.joint_rate.tick(t)
            q = [msg.position[i] for i in index]
            qd = [msg.velocity[i] for i in index] if len(msg.velocity) == len(msg.name) \
                else None
            self.apply(self.supervisor.joint_state(t, q, qd, self.now()))
            self.step_latency.add(time.monotonic() - began)
        except Exception as exc:  # noqa: BLE001 - an exception would end the node
            self.failures.add(repr(exc))
            self.get_logger().error(f'control step failed, no command sent: {exc!r}',
                                    throttle_duration_sec=2.0)

    def _on_teleop(self, msg: TeleopCommand) -> None:
        try:
            self.apply(self.supervisor.teleop_command(
                msg.mode, np.asarray(msg.velocity, dtype=float), stamp_s(msg.header.stamp),
                self.now()))
        except Exception as exc:  # noqa: BLE001 - an exception would end the node
            self.ignored.add(f'teleop command: {exc!r}')
            self.get_logger().error(f'teleop command not taken: {exc!r}',
                                    throttle_duration_sec=2.0)

    # --- the protective field -----------------------------------------------------------------
    def _on_obstacles(self, msg: Obstacles) -> None:
        """Executor thread: what the field must check now (the running plan's coming poses, or
        after a protective stop the pose the brakes hold), for the field thread."""
        try:
            sup, now = self.supervisor, self.now()
            self._obstacles_heard = now
            n = len(msg.x)
            if not all(len(a) == n for a in (msg.y, msg.radius, msg.height, msg.vx, msg.vy)):
                self.ignored.add('perception/obstacles with arrays of different lengths')
                return
            obstacles = [Obstacle(f'obstacle {msg.id[i] if i < len(msg.id) else i}', msg.x[i],
                                  msg.y[i], msg.radius[i], msg.height[i], msg.vx[i], msg.vy[i])
                         for i in range(n)]
            cfg = self.field.config
            if sup.protective and sup.q is not None:
                # Stopped: is anything coming at the arm where the brakes hold it? Once not,
                # for field_clear_time, the load plans again (around what is there).
                times = np.arange(0.0, cfg.horizon + 1e-9, 0.1)
                poses = np.tile(np.asarray(sup.q, dtype=float), (len(times), 1))
            elif sup.plan is not None:
                plan, t_plan = sup.plan, now - sup.plan_start
                poses, times = poses_ahead(lambda t: plan.sample(t).q, max(t_plan, plan.start),
                                           cfg.horizon, cfg.step, plan.end)
            else:
                return
            with self._field_cv:
                self._field_job = (obstacles, poses, times, now)
                self._field_cv.notify()
        except Exception as exc:  # noqa: BLE001 - an exception would end the node
            self.failures.add(f'protective field: {exc!r}')
            self.get_logger().error(f'protective field check not made: {exc!r}',
                                    throttle_duration_sec=2.0)

    def _field_work(self) -> None:
        """The field thread: check the newest job, hand the verdict back."""
        while not self._field_stop.is_set():
            with self._field_cv:
                while self._field_job is None and not self._field_stop.is_set():
                    self._field_cv.wait(0.5)
                job, self._field_job = self._field_job, None
            if job is None:
                continue
            obstacles, poses, times, now = job
            try:
                trip = self.field.check(poses, times, obstacles)
            except Exception as exc:  # noqa: BLE001 - report it, keep the thread
                self.get_logger().error(f'protective field check failed: {exc!r}',
                                        throttle_duration_sec=2.0)
                continue
            with self._field_cv:
                self._field_verdict = (trip, now)
            self._field_ready.trigger()

    def _on_field_checked(self) -> None:
        """Executor thread: a trip stops the plan; a clear field long enough ends the stop."""
        with self._field_cv:
            verdict, self._field_verdict = self._field_verdict, None
        if verdict is None:
            return
        trip, _ = verdict
        sup, now = self.supervisor, self.now()
        cfg = self.field.config
        if trip is not None:
            self._field_clear_since = None
            if not sup.protective:
                self.apply(sup.protective_stop(trip.sentence(cfg.margin), now))
            return
        if sup.protective:
            if self._field_clear_since is None:
                self._field_clear_since = now
            if now - self._field_clear_since >= cfg.clear_time:
                self._field_clear_since = None
                self.apply(sup.field_clear(cfg.clear_time, now))

    def start(self) -> None:
        """Called by excavator_common.spin before spinning: start the field thread."""
        if self.field is not None:
            self._field_thread.start()

    def stop(self) -> None:
        """Called by excavator_common.spin after spinning: end the field thread."""
        self._field_stop.set()
        with self._field_cv:
            self._field_cv.notify()
        if self.field is not None and self._field_thread.is_alive():
            self._field_thread.join(timeout=2.0)

    def _check_watchdog(self) -> None:
        try:
            sup, now = self.supervisor, self.now()
            self.apply(sup.check_watchdog(now))
            if self.field is not None and sup.plan is not None and not sup.protective:
                why = silence(self._obstacles_heard, sup.plan_start, now,
                              self.field.config.stale_time)
                if why is not None:
                    self.apply(sup.protective_stop(why, now))
        except Exception as exc:  # noqa: BLE001
            self.get_logger().error(f'watchdog check failed: {exc!r}', throttle_duration_sec=2.0)

    def _on_estop(self, request, response):
        try:
            out = self.supervisor.emergency_stop(bool(request.data), self.now())
            self.apply(out)
            response.success = True
            response.message = out.answer
        except Exception as exc:  # noqa: BLE001
            response.success = False
            response.message = f'emergency stop request failed: {exc!r}'
            self.get_logger().error(response.message)
        return response

    def _on_stop(self, request, response):
        try:
            out = self.supervisor.stop(self.now())
            self.apply(out)
            response.success = True
            response.message = out.answer
        except Exception as exc:  # noqa: BLE001
            response.success = False
            response.message = f'stop request failed: {exc!r}'
            self.get_logger().error(response.message)
        return response


class TrajectoryFollowerNode(Node):
    """Validates TaskTrajectory plans, hands the verdicts to the supervisor, publishes status."""

    def __init__(self, controller: JointControllerNode):
        super().__init__('trajectory_follower')
        d = Defaults('trajectory_follower')
        p = declare(self, [
            Param('frame_id', d.string('frame_id'), 'frame of the plans (an empty frame_id is '
                  'taken as this one) and of the status'),
            Param('sample_period', d.number('sample_period'), 'grid on which plans are '
                  'resampled, checked and executed', 's', 0.001, 0.1),
            Param('velocity_limit_fraction', d.number('velocity_limit_fraction'), 'share of the '
                  "model's joint velocity limits a plan may use", '', 0.01, 1.0),
            Param('effort_limit_fraction', d.number('effort_limit_fraction'), 'share of the '
                  "model's effort limits the feed-forward of a plan may use", '', 0.01, 1.0),
            Param('start_tolerance', d.number('start_tolerance'), "largest distance of a plan's "
                  'point 0 from the measured pivot', 'm', 0.0, 2.0),
            Param('start_tolerance_pitch', d.number('start_tolerance_pitch'), 'largest '
                  "difference of a plan's point 0 from the measured bucket pitch", 'rad', 0.0,
                  1.0),
            Param('start_tolerance_joint', d.number('start_tolerance_joint'), 'largest joint '
                  "difference of the IK of a plan's point 0 from the measured joints", 'rad',
                  0.0, 1.0),
            Param('status_rate', d.number('status_rate'), 'control/status heartbeat rate in sim '
                  'time', 'Hz', 0.1, 100.0, read_only=True),
            Param('check_latency_warn', d.number('check_latency_warn'), 'plan check time (wall, '
                  'plan in to verdict) whose p95 above this warns on /diagnostics, above 4 times '
                  'it errs', 's', 0.001, 60.0),
        ])
        self.controller = controller
        self.supervisor = controller.supervisor
        self.kin = ExcavatorKinematics()  # the worker thread's own (not shared between threads)
        self.frame_id = p['frame_id']
        self.config = FollowerConfig(
            sample_period=p['sample_period'],
            velocity_limit_fraction=p['velocity_limit_fraction'],
            effort_limit_fraction=p['effort_limit_fraction'],
            start_tolerance=p['start_tolerance'],
            start_tolerance_pitch=p['start_tolerance_pitch'],
            start_tolerance_joint=p['start_tolerance_joint'])
        self.add_post_set_parameters_callback(self._on_params_applied)
        self.diag = Diagnostics(self)
        self.check_latency = self.diag.latency('plan check latency', p['check_latency_warn'],
                                               4.0 * p['check_latency_warn'])
        # A refused plan is an answer (control/status says why), not a fault of this node.
        self.refused = self.diag.drops('plans refused', warn=2**31, word='refused')
        self.status_pub = self.create_publisher(ControlStatus, 'control/status', LATCHED)
        self.create_subscription(TaskTrajectory, 'control/task_trajectory', self._on_plan,
                                 RELIABLE)
        # The IK check of a plan takes tens of ms: a worker thread does it, so that the control
        # loop does not stall meanwhile; a guard condition hands each verdict back to the
        # executor thread, which alone touches the supervisor.
        self._jobs = queue.Queue()
        self._results = queue.Queue()
        self._stop = threading.Event()
        self._ready = self.create_guard_condition(self._on_checked)
        self._worker = threading.Thread(target=self._work, name='plan_check', daemon=True)
        self.create_timer(1.0 / p['status_rate'], self._heartbeat)
        controller.on_status = self._publish_status
        self._heartbeat()
        self.get_logger().info('trajectory follower: plans on control/task_trajectory, status '
                               'on control/status')

    def start(self) -> None:
        """Called by excavator_common.spin before spinning."""
        self._worker.start()

    def stop(self) -> None:
        """Called by excavator_common.spin after spinning: end the worker thread."""
        self._stop.set()
        self._jobs.put(None)
        if self._worker.is_alive():
            self._worker.join(timeout=2.0)

    def _on_params_applied(self, changes) -> None:
        for change in changes:
            if change.name == 'frame_id':
                self.frame_id = change.value
            elif hasattr(self.config, change.name):
                setattr(self.config, change.name, float(change.value))

    def _heartbeat(self) -> None:
        self._publish_status(self.supervisor.status)

    def _publish_status(self, status: Status) -> None:
        try:
            msg = ControlStatus()
            msg.header.stamp = self.get_clock().now().to_msg()
            msg.header.frame_id = self.frame_id
            msg.code = STATE_CODES[status.state]
            msg.state = status.state
            msg.message = status.message
            msg.trajectory_stamp = status.plan_stamp if status.plan_stamp is not None else Time()
            msg.progress = float(min(max(status.progress, 0.0), 1.0))
            msg.tracking_error = [float(v) for v in status.tracking_error]
            msg.tracking_rms = float(status.tracking_rms)
            msg.tracking_max = float(status.tracking_max)
            self.status_pub.publish(msg)
        except Exception as exc:  # noqa: BLE001
            self.get_logger().error(f'status not published: {exc!r}', throttle_duration_sec=2.0)

    # --- plans: quick checks here, the IK check in the worker thread ----------------------------
    def _apply(self, out: Output) -> None:
        for status in out.statuses:
            if status.state == 'rejected':
                self.refused.add(status.message)
        self.controller.apply(out, self.get_logger())

    def _layout(self, msg: TaskTrajectory) -> Optional[str]:
        """What is wrong with the plan's message itself (its frame), or None."""
        if msg.header.frame_id not in ('', self.frame_id):
            return (f'the plan is in frame "{msg.header.frame_id}"; control takes plans in '
                    f'"{self.frame_id}"')
        return None

    def _on_plan(self, msg: TaskTrajectory) -> None:
        try:
            sup = self.supervisor
            why = sup.plan_refusal(self.controller.now(), self._layout(msg))
            if why:
                self._apply(sup.reject(msg.header.stamp, why))
                return
            self._jobs.put((msg, sup.q.copy(), sup.payload_kg, dataclasses.replace(self.config),
                            time.monotonic()))
        except Exception as exc:  # noqa: BLE001 - an exception would end the node
            self._apply(self.supervisor.reject(
                msg.header.stamp, f'internal error while checking the plan: {exc!r}'))

    def _work(self) -> None:
        """The worker thread: validate plans one after the other, hand back the verdicts."""
        while not self._stop.is_set():
            try:
                job = self._jobs.get(timeout=0.5)
            except queue.Empty:
                continue
            if job is None:
                return
            msg, q_now, payload_kg, config, came = job
            try:
                ff = FeedForward(self.kin, payload_kg)
                result = validate(self.kin, msg.dims, msg.time_from_start, msg.positions,
                                  msg.velocities, msg.accelerations, q_now, config, ff.torque,
                                  msg.efforts)
            except Exception as exc:  # noqa: BLE001 - report it as a refusal
                result = Validation(False, f'internal error while checking the plan: {exc!r}')
            self.check_latency.add(time.monotonic() - came)
            self._results.put((msg, result))
            self._ready.trigger()

    def _on_checked(self) -> None:
        """Executor thread: hand the worker's verdicts to the supervisor."""
        while True:
            try:
                msg, result = self._results.get_nowait()
            except queue.Empty:
                return
            stamp = msg.header.stamp
            try:
                self._apply(self.supervisor.offer_plan(
                    stamp, stamp_s(stamp), result, self.controller.now(), self._layout(msg)))
            except Exception as exc:  # noqa: BLE001
                self._apply(self.supervisor.reject(
                    stamp, f'internal error while starting the plan: {exc!r}'))


def _make_nodes() -> List[Node]:
    controller = JointControllerNode()
    return [controller, TrajectoryFollowerNode(controller)]


def main(args=None) -> None:
    spin(_make_nodes, args=args, name='control_node')


if __name__ == '__main__':
    main()
