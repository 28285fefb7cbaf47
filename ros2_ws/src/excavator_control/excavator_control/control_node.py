"""Control: the trajectory follower and the joint controller, two nodes in one process.

    ros2_ws/install/excavator_control/lib/excavator_control/control_node --ros-args \
        --params-file .../share/excavator_control/config/control.yaml

Why two Node objects, composed on one single-threaded executor:

* each has the parameters of its own job (`trajectory_follower`: validation limits and the
  status rate; `joint_controller`: gains, payload, watchdog), so a gain change names the node
  that uses it, and the joint controller could later be replaced (ros2_control) alone;
* the validated plan (a joint-space grid, e.g. 1000 x 12 numbers) passes from the follower to
  the controller as a Python object, not over a topic: nothing to serialise, and the controller
  samples it at the exact sim time of each measurement. One executor thread runs both nodes'
  callbacks, so they share that object without locks;
* the one other thread: checking a plan (IK of every point and of a 10 ms grid, RNEA efforts)
  takes tens of ms, so the follower does it in a worker thread on copies (the plan, the measured
  joints, the payload) and hands the verdict back to the executor thread through a guard
  condition; the control loop runs on meanwhile.

The joint controller runs on each /joint_states message (100 Hz of sim time from the simulator:
the loop rate is the measurement rate, and each command uses the newest measurement, without the
extra sample of delay that a free-running timer would add). At the joint state's stamp t it
samples the reference (the plan, or the hold pose), computes feed-forward + PID (pid.py) and
publishes effort_controller/commands. All timing is sim time (use_sim_time).

States (control/status, excavator_interfaces/ControlStatus, latched, on change and at
status_rate): idle (no joint state yet), holding, executing, done (holding the plan's last
point), rejected (the last plan was refused; holding), teleop (an operator drives the arm
through teleop/command), watchdog, estop.

Teleoperation (teleop/command, excavator_interfaces/TeleopCommand, RELIABLE): joint rates
[rad/s] or task rates (pivot x, y, z [m/s], pitch q [rad/s]), integrated into the reference by
teleop_reference.py (speed, acceleration and joint limits; task rates through the kinematics
core's joint_velocities). It goes through this controller like a plan does: the feed-forward and
the PID track the integrated reference, and the simulator's brakes, the watchdog and the
e-stop act on it the same way. Who has the arm, in order:

1. the emergency stop: while it is engaged every teleop command is ignored (said once);
   after the release the arm holds, and the next non-zero command drives again;
2. the operator: a non-zero teleop command takes over from holding, from a finished or
   refused plan, and from a plan in progress (the plan is aborted: the person at the controls
   overrides the autonomy, as on a machine). The takeover is bumpless: the teleop reference
   starts from the reference of that instant (the plan's position and velocity, or the hold
   pose at rest). Zero commands never take over (a UI left open does not fight the planner);
   they only keep a teleop session alive;
3. plans: a plan that arrives while the operator drives (a non-zero command within
   teleop_deadman_timeout, or the teleop reference still moving) is refused with a reason;
   once the arm rests under teleop, a plan is accepted and takes over.

The deadman: when no command (zero or not) has come for teleop_deadman_timeout [s of sim
time], the teleop reference is brought to rest within the acceleration limits and the
controller holds that pose (state holding). A command older than that timeout when it arrives
(by its sim-time stamp) is ignored. The watchdog, the e-stop and a sim time jump back end a
teleop session at once.

Faults, and the choices made:

* Watchdog: when the newest joint state is older than watchdog_timeout [s of sim time], the
  controller publishes nothing (there is no feedback to hold with), so the simulator's brakes
  engage after its command_timeout; the plan is aborted and the status says 'watchdog'. Fresh
  joint states bring it back to holding the pose where the brakes stopped the arm.
* Emergency stop (control/emergency_stop, std_srvs/SetBool; true engages, false releases): the
  plan is aborted, the controller brings the arm to rest (reference: the measured pose at zero
  velocity, so only damping, the feed-forward's gravity and the integrator's torque act) until
  it is at rest or for at most estop_stop_time, then stops commanding so the brakes hold. A
  plan sent meanwhile is refused. Releasing it holds the pose the arm is in. The e-stop ends
  with the brakes rather than a controller hold because it must not depend on the controller.
* A plan that arrives while another executes replaces it if it passes the checks (its point 0
  must be where the arm is); a refused plan leaves the motion in progress alone.
* Sim time that jumps back (a simulator reset) drops the plan and holds the measured pose.

Limits:

* The loop's latency (DDS and Python, 1-2 ms of wall time) is fixed in wall time, so in sim time
  it grows with the simulator's speed-up, and a loop that cannot keep up skips joint states. At
  real_time_factor 1 it commands every joint state (bench/bench_control.py); with --fast on a
  busy 2-core machine it did not (real-time factor 4.4, load 5: about half the joint states got
  no command and the tracking error reached metres). Run closed-loop work at factor 1.
* payload_kg is what the feed-forward assumes; it is a parameter that can be set while running
  (0 after a dump). Until then the integrator takes up the difference, which costs a few cm of
  sag or rise when the controller takes over from the brakes with the wrong payload.
"""
import dataclasses
import math
import queue
import sys
import threading
from typing import Callable, List, Optional

from builtin_interfaces.msg import Time
from excavator_description.kinematics import ExcavatorKinematics
from excavator_interfaces.msg import ControlStatus, TaskTrajectory, TeleopCommand
from excavator_common.params import declare, length_check, Param
import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool

from .follower import FollowerConfig, JointPlan, validate, Validation
from .pid import FeedForward, gain_problem, JointController, PidGains
from .teleop_reference import command_problem, TeleopConfig, TeleopReference

# Commands and plans: reliable. Status: latched for late joiners. Joint states: the newest only
# (a control loop that falls behind must not work through a queue of old measurements).
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                      history=HistoryPolicy.KEEP_LAST)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
NEWEST = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
                    history=HistoryPolicy.KEEP_LAST)

# Defaults; control.yaml holds the same values with their units.
KP = [4.0e6, 1.2e7, 6.0e6, 8.0e5]
KI = [8.0e6, 4.8e7, 2.4e7, 3.2e6]
KD = [1.5e6, 2.5e6, 6.0e5, 5.0e4]
I_LIMIT = [4.0e4, 3.0e5, 1.0e5, 4.0e4]
# A step longer than this [s] between joint states does not integrate (a stall, not a period).
MAX_DT = 0.1


def to_seconds(stamp: Time) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def _gain_check(name: str):
    return lambda value: gain_problem(name, value)


def _cm(metres: float) -> str:
    return f'{metres * 100.0:.1f} cm'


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


class JointControllerNode(Node):
    """Feed-forward + PID on each joint state; holds, executes plans, watchdog and e-stop."""

    def __init__(self):
        super().__init__('joint_controller')
        p = declare(self, [
            Param('kp', KP, 'proportional gains, joint order swing, boom, stick, bucket',
                  'N*m/rad', check=_gain_check('kp')),
            Param('ki', KI, 'integral gains', 'N*m/(rad*s)', check=_gain_check('ki')),
            Param('kd', KD, 'derivative gains on the velocity error', 'N*m*s/rad',
                  check=_gain_check('kd')),
            Param('i_limit', I_LIMIT, 'largest torque the integrator may hold, per joint',
                  'N*m', check=_gain_check('i_limit')),
            Param('payload_kg', 1600.0, 'mass in the bucket for the gravity and inertia '
                  'feed-forward (1600: a full bucket)', 'kg', 0.0, 5000.0),
            Param('watchdog_timeout', 0.1, 'sim time without a fresh joint state before the '
                  'motion stops', 's', 0.02, 5.0),
            Param('estop_stop_time', 0.5, 'after an emergency stop, the longest sim time the '
                  'controller damps the arm to rest before it stops commanding', 's', 0.0, 5.0),
            Param('estop_rest_speed', 0.01, 'joint speed under which the arm counts as at rest '
                  'after an emergency stop', 'rad/s', 0.0, 1.0),
            Param('joint_names', ['swing_joint', 'boom_joint', 'stick_joint', 'bucket_joint'],
                  'the joints in command order (as in the model)', read_only=True,
                  check=length_check(4)),
            Param('teleop_deadman_timeout', 0.3, 'sim time without a teleop command before the '
                  'arm comes to rest and holds', 's', 0.01, 10.0),
            Param('teleop_speed_fraction', 0.9, "share of the model's joint velocity limits "
                  'teleop may use', '', 0.01, 1.0),
            Param('teleop_task_speed_limit', 3.0, 'largest bucket pivot speed in task-space '
                  'teleop', 'm/s', 0.01, 10.0),
            Param('teleop_pitch_rate_limit', 1.2, 'largest bucket pitch rate in task-space '
                  'teleop', 'rad/s', 0.01, 10.0),
            Param('teleop_accel_limit', [0.3, 1.0, 1.5, 3.0], 'largest joint accelerations of '
                  'the teleop reference, joint order', 'rad/s^2', check=_accel_check),
            Param('teleop_limit_margin', 0.02, 'the teleop reference stops this far inside the '
                  'joint limits', 'rad', 0.0, 0.5),
            Param('teleop_max_lead', 0.1, 'largest lead of the teleop reference over the '
                  'measured joints', 'rad', 0.001, 1.0),
        ])
        self.kin = ExcavatorKinematics()
        if list(p['joint_names']) != list(self.kin.joint_names):
            raise ValueError(f"joint_names must be the model's {list(self.kin.joint_names)}, "
                             f'got {list(p["joint_names"])}')
        self.joint_names = list(self.kin.joint_names)
        self.gains = {name: list(p[name]) for name in ('kp', 'ki', 'kd', 'i_limit')}
        self.control = JointController(self.kin, PidGains.from_lists(**self.gains),
                                       p['payload_kg'])
        self.teleop = TeleopReference(self.kin, TeleopConfig(**{
            field: (list(p[name]) if name == 'teleop_accel_limit' else p[name])
            for name, field in TELEOP_PARAMS.items()}))
        self._ignored_teleop = ''  # why teleop commands are ignored (said once per reason)
        self._teleop_key = None    # what the teleop status last said
        self.watchdog_timeout = p['watchdog_timeout']
        self.estop_stop_time = p['estop_stop_time']
        self.estop_rest_speed = p['estop_rest_speed']
        self.add_post_set_parameters_callback(self._on_params_applied)

        self.cmd_pub = self.create_publisher(Float64MultiArray, 'effort_controller/commands',
                                             RELIABLE)
        self.create_subscription(JointState, 'joint_states', self._on_joint_state, NEWEST)
        self.create_service(SetBool, 'control/emergency_stop', self._on_estop)
        self.create_subscription(TeleopCommand, 'teleop/command', self._on_teleop, RELIABLE)
        self.create_timer(0.02, self._check_watchdog)  # 50 Hz of sim time

        # Measurement.
        self.q: Optional[np.ndarray] = None
        self.qd: Optional[np.ndarray] = None
        self.last_stamp: Optional[float] = None  # [s] sim time of the newest joint state
        self._index: Optional[List[int]] = None
        self._index_names: List[str] = []
        # Reference.
        self.hold_q: Optional[np.ndarray] = None
        self._hold_task = None  # (hold_q, its FK)
        self.plan: Optional[JointPlan] = None
        self.plan_start = 0.0  # [s] sim time of the plan's t = 0
        # Status.
        self.state = 'idle'
        self.message = 'waiting for joint_states'
        self.plan_stamp = Time()
        self.progress = 0.0
        self.tracking_error = np.zeros(4)
        self.on_change: Optional[Callable[[], None]] = None
        self._stats = None
        # Faults.
        self.watchdog_tripped = False
        self.estop = False
        self.estop_commanding = False
        self.estop_time = 0.0
        if not self.get_parameter('use_sim_time').value:
            self.get_logger().warning(
                'use_sim_time is false: joint states stamped in sim time will look stale and '
                'nothing will be commanded; start with the params file (scripts/'
                'start_control.sh) or -p use_sim_time:=true')
        self.get_logger().info(
            f'joint controller: kp {self.gains["kp"]}, ki {self.gains["ki"]}, kd '
            f'{self.gains["kd"]}, payload {p["payload_kg"]:g} kg, watchdog '
            f'{self.watchdog_timeout:g} s; waiting for joint_states')

    # --- parameters -----------------------------------------------------------------------------
    def _on_params_applied(self, changes) -> None:
        """Apply values that passed the checks in params.declare."""
        gains_changed = False
        for change in changes:
            if change.name in self.gains:
                self.gains[change.name] = list(change.value)
                gains_changed = True
            elif change.name == 'payload_kg':
                self.control.feed_forward.set_payload(change.value)
            elif change.name == 'watchdog_timeout':
                self.watchdog_timeout = float(change.value)
            elif change.name == 'estop_stop_time':
                self.estop_stop_time = float(change.value)
            elif change.name == 'estop_rest_speed':
                self.estop_rest_speed = float(change.value)
            elif change.name in TELEOP_PARAMS:
                value = change.value
                value = [float(v) for v in value] if change.name == 'teleop_accel_limit' \
                    else float(value)
                setattr(self.teleop.config, TELEOP_PARAMS[change.name], value)
        if gains_changed:
            self.control.pid.set_gains(PidGains.from_lists(**self.gains))
            self.get_logger().info(f'new gains: kp {self.gains["kp"]}, ki {self.gains["ki"]}, '
                                   f'kd {self.gains["kd"]}, i_limit {self.gains["i_limit"]}')

    @property
    def payload_kg(self) -> float:
        return self.control.feed_forward.payload_kg

    # --- status ---------------------------------------------------------------------------------
    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def set_state(self, state: str, message: str, plan_stamp: Optional[Time] = None) -> None:
        self.state = state
        self.message = message
        if plan_stamp is not None:
            self.plan_stamp = plan_stamp
        if self.on_change is not None:
            self.on_change()

    def fresh(self) -> bool:
        """True when the newest joint state is within watchdog_timeout of sim time now."""
        return self.last_stamp is not None and \
            self._now() - self.last_stamp <= self.watchdog_timeout

    def _abort(self, why: str) -> str:
        """Drop the plan or the teleop session in progress; return a clause for the status."""
        if self.teleop.active:
            self.teleop.stop()
            self.get_logger().warning(f'teleop ended: {why}')
            return '; teleop ended'
        if self.plan is None:
            return ''
        self.plan = None
        note = f'; the trajectory was aborted at {100.0 * self.progress:.0f} %'
        self.get_logger().warning(f'trajectory aborted at {100.0 * self.progress:.0f} %: {why}')
        return note

    # --- plans (called by the follower, same thread) ---------------------------------------------
    def execute(self, plan: JointPlan, start: float, stamp: Time) -> None:
        """Run plan with its t = 0 at sim time start [s]; replaces a plan in progress."""
        replaced = self.plan is not None
        if self.teleop.active:
            self.teleop.stop()
        self.plan = plan
        self.plan_start = start
        self.progress = 0.0
        self._stats = {'n': 0, 'sq': 0.0, 'max': 0.0, 'pitch': 0.0}
        what = 'replacing the one in progress' if replaced else 'from the held pose'
        self.set_state('executing', f'executing a {plan.end - plan.start:.2f} s trajectory '
                       f'({plan.points} points) starting at t = {start:.3f} s, {what}', stamp)

    def report_rejection(self, stamp: Time, reason: str) -> None:
        """A refused plan: 'rejected' while holding; one 'rejected' status otherwise."""
        if self.state in ('holding', 'done', 'rejected'):
            self.set_state('rejected', reason, stamp)
            return
        # Executing, or in a fault: say it once, then go on reporting what control does.
        saved = (self.state, self.message, self.plan_stamp)
        self.set_state('rejected', reason, stamp)
        self.state, self.message, self.plan_stamp = saved

    # --- the control loop -----------------------------------------------------------------------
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
            self._step(msg)
        except Exception as exc:  # noqa: BLE001 - an exception would end the node
            self.get_logger().error(f'control step failed, no command sent: {exc!r}',
                                    throttle_duration_sec=2.0)

    def _step(self, msg: JointState) -> None:
        index = self._joint_index(list(msg.name))
        if index is None or len(msg.position) != len(msg.name):
            self.get_logger().warning(
                f'joint_states ignored: it must name {self.joint_names} with a position each; '
                f'got names {list(msg.name)} and {len(msg.position)} positions',
                throttle_duration_sec=2.0)
            return
        t = to_seconds(msg.header.stamp)
        now = self._now()
        if t == 0.0:
            t = now  # unstamped: take it as current
        q = np.array([msg.position[i] for i in index], dtype=float)
        if len(msg.velocity) == len(msg.name):
            qd = np.array([msg.velocity[i] for i in index], dtype=float)
        elif self.q is not None and self.last_stamp is not None and t > self.last_stamp:
            qd = (q - self.q) / (t - self.last_stamp)
        else:
            qd = np.zeros(4)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
            self.get_logger().warning(f'joint_states ignored: positions {q} or velocities {qd} '
                                      'are not finite', throttle_duration_sec=2.0)
            return
        if self.last_stamp is not None and t < self.last_stamp - 1e-6:
            note = self._abort('sim time jumped back')
            self.get_logger().warning(
                f'sim time jumped back from {self.last_stamp:.3f} s to {t:.3f} s (simulator '
                'reset?): holding the measured pose')
            self.last_stamp = None
            self.hold_q = q.copy()
            self.control.pid.reset()
            if not self.estop:
                self.set_state('holding', 'sim time jumped back (simulator reset?): holding the '
                               f'measured pose{note}')
        dt = t - self.last_stamp if self.last_stamp is not None else 0.0
        if now - t > self.watchdog_timeout:
            return  # stale; the watchdog timer reports it
        self.q, self.qd, self.last_stamp = q, qd, t
        if self.watchdog_tripped:
            self.watchdog_tripped = False
            self.hold_q = q.copy()
            if not self.estop:
                self.set_state('holding', 'joint states are back: holding the pose where the '
                               'brakes stopped the arm')
            self.get_logger().info('joint states are back; holding the measured pose')
            dt = 0.0
        if self.hold_q is None:
            self.hold_q = q.copy()
            self.set_state('holding', 'holding the pose at start-up '
                           f'{np.array2string(q, precision=3)} rad')
        if not 0.0 < dt <= MAX_DT:
            dt = 0.0
        if self.estop:
            self._estop_step(q, qd, t, dt)
            return

        if self.teleop.active:
            self._teleop_step(q, qd, t, dt)
            return
        ref = None
        if self.plan is not None:
            ref = self.plan.sample(t - self.plan_start)
            terms = self.control.command(ref.q, ref.qd, ref.qdd, q, qd, dt)
        else:
            zero = np.zeros(4)
            terms = self.control.command(self.hold_q, zero, zero, q, qd, dt)
        self._publish(terms.tau)

        if ref is not None:
            err = ref.task - self.kin.fk(q)
            err[3] = math.remainder(err[3], 2.0 * math.pi)
            self.tracking_error = err
            self.progress = ref.progress
            if t >= self.plan_start + self.plan.start:
                s = self._stats
                e = float(np.linalg.norm(err[:3]))
                s['n'] += 1
                s['sq'] += e * e
                s['max'] = max(s['max'], e)
                s['pitch'] = max(s['pitch'], abs(err[3]))
            if ref.finished:
                self._finish(err)
        else:
            # Holding: the error against the hold pose (whose FK is computed once).
            if self._hold_task is None or self._hold_task[0] is not self.hold_q:
                self._hold_task = (self.hold_q, self.kin.fk(self.hold_q))
            err = self._hold_task[1] - self.kin.fk(q)
            err[3] = math.remainder(err[3], 2.0 * math.pi)
            self.tracking_error = err

    # --- teleoperation --------------------------------------------------------------------------
    def _on_teleop(self, msg: TeleopCommand) -> None:
        try:
            self._take_teleop(msg)
        except Exception as exc:  # noqa: BLE001 - an exception would end the node
            self.get_logger().error(f'teleop command not taken: {exc!r}',
                                    throttle_duration_sec=2.0)

    def _ignore_teleop(self, key: str, text: str) -> None:
        """Say once (per reason, until a command is taken again) why commands are ignored."""
        if key != self._ignored_teleop:
            self._ignored_teleop = key
            self.get_logger().warning(f'teleop commands ignored: {text}')

    def _take_teleop(self, msg: TeleopCommand) -> None:
        now = self._now()
        velocity = np.asarray(msg.velocity, dtype=float)
        why = command_problem(msg.mode, velocity)
        if why:
            self._ignore_teleop('bad', why)
            return
        timeout = self.teleop.config.deadman_timeout
        stamp = to_seconds(msg.header.stamp)
        if abs(now - stamp) > timeout:
            self._ignore_teleop('stale', f'a command stamped {stamp:.3f} s arrived at sim time '
                                f'{now:.3f} s, more than teleop_deadman_timeout {timeout:g} s '
                                'apart; stamp commands with sim time (use_sim_time)')
            return
        if self.estop:
            self._ignore_teleop('estop', 'the emergency stop is engaged; release it '
                                '(control/emergency_stop with data: false) to drive again')
            return
        if self.q is None or self.watchdog_tripped or not self.fresh():
            self._ignore_teleop('watchdog', 'no fresh joint states: the arm cannot be driven')
            return
        self._ignored_teleop = ''
        if self.teleop.active:
            self.teleop.command(msg.mode, velocity, now)
            return
        if not np.any(velocity != 0.0):
            return  # zero commands never take over
        zero = np.zeros(4)
        if self.plan is not None:
            ref = self.plan.sample(self.last_stamp - self.plan_start)
            q0, qd0 = ref.q, ref.qd
            note = self._abort('an operator took over (teleop/command)')
            note = note.replace('; the trajectory was aborted', ', aborting the trajectory')
        else:
            q0, qd0, note = self.hold_q, zero, ''
        self.teleop.start(q0, qd0, self.last_stamp)
        self.teleop.command(msg.mode, velocity, now)
        self._teleop_key = None
        self.progress = 0.0
        self.get_logger().info(f'teleop: an operator drives the arm in {msg.mode} mode{note}')
        self.set_state('teleop', f'teleop: driving in {msg.mode} mode{note}')

    def _teleop_step(self, q: np.ndarray, qd: np.ndarray, t: float, dt: float) -> None:
        r = self.teleop.step(t, q, dt)
        terms = self.control.command(r.q, r.qd, r.qdd, q, qd, dt)
        self._publish(terms.tau)
        err = self.kin.fk(r.q) - self.kin.fk(q)
        err[3] = math.remainder(err[3], 2.0 * math.pi)
        self.tracking_error = err
        timeout = self.teleop.config.deadman_timeout
        if r.finished:
            self.teleop.stop()
            # An arm that lags its reference (against an obstacle) is held where it is, not
            # pushed on towards where the operator wanted it.
            stuck = bool(np.any(np.abs(r.q - q) > 0.5 * self.teleop.config.max_lead))
            self.hold_q = q.copy() if stuck else r.q
            text = (f'teleop ended: no command for {timeout:g} s of sim time; holding the pose '
                    'the arm came to rest at' + (' (the measured one: the arm lagged its '
                                                 'reference, stuck?)' if stuck else ''))
            self.get_logger().info(text)
            self.set_state('holding', text)
            return
        key = (self.teleop.mode, r.expired, r.at_limit, r.leash)
        if key != self._teleop_key:
            self._teleop_key = key
            text = f'teleop: driving in {self.teleop.mode} mode'
            if r.expired:
                text = f'teleop: no command for {timeout:g} s of sim time; coming to rest'
            if r.at_limit:
                text += '; a joint limit stops part of the motion'
            if r.leash:
                text += (f'; the arm lags its reference by over {self.teleop.config.max_lead:g} '
                         'rad (stuck or overloaded?)')
            self.set_state('teleop', text)

    def _finish(self, err: np.ndarray) -> None:
        self.hold_q = self.plan.final_q
        self.plan = None
        self.progress = 1.0
        s = self._stats
        rms = math.sqrt(s['sq'] / s['n']) if s['n'] else float('nan')
        text = (f'trajectory done: tracking error RMS {_cm(rms)}, max {_cm(s["max"])}, final '
                f'{_cm(float(np.linalg.norm(err[:3])))}; bucket pitch max '
                f'{math.degrees(s["pitch"]):.2f} deg; holding its last point')
        self.get_logger().info(text)
        self.set_state('done', text)

    def _estop_step(self, q: np.ndarray, qd: np.ndarray, t: float, dt: float) -> None:
        """Damp the arm to rest at the measured pose, then stop commanding (brakes)."""
        if not self.estop_commanding:
            return
        at_rest = bool(np.all(np.abs(qd) <= self.estop_rest_speed))
        if at_rest or t - self.estop_time >= self.estop_stop_time:
            self.estop_commanding = False
            self.get_logger().info(
                f'emergency stop: arm {"at rest" if at_rest else "still moving"} after '
                f'{t - self.estop_time:.2f} s; no more commands, the brakes hold')
        zero = np.zeros(4)
        # The last command holds gravity at rest; the simulator keeps it until its brakes engage.
        terms = self.control.command(q, zero, zero, q, qd, 0.0)
        self._publish(terms.tau)

    def _publish(self, tau: np.ndarray) -> None:
        msg = Float64MultiArray()
        msg.data = tau.tolist()
        self.cmd_pub.publish(msg)

    # --- faults ---------------------------------------------------------------------------------
    def _check_watchdog(self) -> None:
        try:
            if self.last_stamp is None or self.watchdog_tripped:
                return
            age = self._now() - self.last_stamp
            if age <= self.watchdog_timeout:
                return
            self.watchdog_tripped = True
            note = self._abort('watchdog')
            text = (f'watchdog: the newest joint state is {age:.3f} s old (limit '
                    f'{self.watchdog_timeout:g} s of sim time): no commands, the brakes hold'
                    f'{note}; fresh joint states bring back holding')
            self.get_logger().error(text)
            if not self.estop:
                self.set_state('watchdog', text)
        except Exception as exc:  # noqa: BLE001
            self.get_logger().error(f'watchdog check failed: {exc!r}', throttle_duration_sec=2.0)

    def _on_estop(self, request, response):
        try:
            now = self._now()
            if request.data:
                if self.estop:
                    response.success = True
                    response.message = 'the emergency stop was already engaged'
                else:
                    self.estop = True
                    self.estop_commanding = self.q is not None and self.fresh()
                    self.estop_time = self.last_stamp if self.last_stamp is not None else now
                    note = self._abort('emergency stop')
                    response.success = True
                    response.message = (f'emergency stop engaged at t = {now:.3f} s: the arm is '
                                        'brought to rest, then commands stop and the brakes '
                                        f'hold{note}; plans are refused until it is released '
                                        '(data: false)')
                    self.get_logger().warning(response.message)
                    self.set_state('estop', response.message)
            else:
                if not self.estop:
                    response.success = True
                    response.message = 'the emergency stop was not engaged; nothing to release'
                else:
                    self.estop = False
                    self.estop_commanding = False
                    self.hold_q = self.q.copy() if self.q is not None else None
                    response.success = True
                    if self.watchdog_tripped or self.q is None:
                        response.message = ('emergency stop released; no fresh joint states, so '
                                            'nothing is commanded until they come')
                        self.set_state('watchdog' if self.watchdog_tripped else 'idle',
                                       response.message)
                    else:
                        response.message = (f'emergency stop released at t = {now:.3f} s: '
                                            'holding the pose the arm is in')
                        self.set_state('holding', response.message)
                    self.get_logger().info(response.message)
        except Exception as exc:  # noqa: BLE001
            response.success = False
            response.message = f'emergency stop request failed: {exc!r}'
            self.get_logger().error(response.message)
        return response


class TrajectoryFollowerNode(Node):
    """Validates TaskTrajectory plans, hands them to the controller, publishes the status."""

    def __init__(self, controller: JointControllerNode):
        super().__init__('trajectory_follower')
        p = declare(self, [
            Param('frame_id', 'base_link', 'frame of the plans (an empty frame_id is taken as '
                  'this one) and of the status'),
            Param('sample_period', 0.01, 'grid on which plans are resampled, checked and '
                  'executed', 's', 0.001, 0.1),
            Param('velocity_limit_fraction', 1.0, "share of the model's joint velocity limits "
                  'a plan may use', '', 0.01, 1.0),
            Param('effort_limit_fraction', 1.0, "share of the model's effort limits the "
                  'feed-forward of a plan may use', '', 0.01, 1.0),
            Param('start_tolerance', 0.05, "largest distance of a plan's point 0 from the "
                  'measured pivot', 'm', 0.0, 2.0),
            Param('start_tolerance_pitch', 0.05, "largest difference of a plan's point 0 from "
                  'the measured bucket pitch', 'rad', 0.0, 1.0),
            Param('start_tolerance_joint', 0.1, "largest joint difference of the IK of a plan's "
                  'point 0 from the measured joints', 'rad', 0.0, 1.0),
            Param('status_rate', 10.0, 'control/status heartbeat rate in sim time', 'Hz', 0.1,
                  100.0, read_only=True),
        ])
        self.controller = controller
        self.kin = ExcavatorKinematics()
        self.frame_id = p['frame_id']
        self.config = FollowerConfig(
            sample_period=p['sample_period'],
            velocity_limit_fraction=p['velocity_limit_fraction'],
            effort_limit_fraction=p['effort_limit_fraction'],
            start_tolerance=p['start_tolerance'],
            start_tolerance_pitch=p['start_tolerance_pitch'],
            start_tolerance_joint=p['start_tolerance_joint'])
        self.add_post_set_parameters_callback(self._on_params_applied)
        self.status_pub = self.create_publisher(ControlStatus, 'control/status', LATCHED)
        self.create_subscription(TaskTrajectory, 'control/task_trajectory', self._on_plan,
                                 RELIABLE)
        # The IK check of a plan takes tens of ms: a worker thread does it, so that the control
        # loop does not stall meanwhile; a guard condition hands each verdict back to the
        # executor thread, which alone touches the controller's state.
        self._jobs = queue.Queue()
        self._results = queue.Queue()
        self._stop = threading.Event()
        self._ready = self.create_guard_condition(self._on_checked)
        self._worker = threading.Thread(target=self._work, name='plan_check', daemon=True)
        self._worker.start()
        self.create_timer(1.0 / p['status_rate'], self._publish_status)
        controller.on_change = self._publish_status
        self._publish_status()
        self.get_logger().info('trajectory follower: plans on control/task_trajectory, status '
                               'on control/status')

    def _on_params_applied(self, changes) -> None:
        for change in changes:
            if change.name == 'frame_id':
                self.frame_id = change.value
            elif hasattr(self.config, change.name):
                setattr(self.config, change.name, float(change.value))

    def _publish_status(self) -> None:
        try:
            c = self.controller
            msg = ControlStatus()
            msg.header.stamp = self.get_clock().now().to_msg()
            msg.header.frame_id = self.frame_id
            msg.state = c.state
            msg.message = c.message
            msg.trajectory_stamp = c.plan_stamp
            msg.progress = float(min(max(c.progress, 0.0), 1.0))
            msg.tracking_error = [float(v) for v in c.tracking_error]
            self.status_pub.publish(msg)
        except Exception as exc:  # noqa: BLE001
            self.get_logger().error(f'status not published: {exc!r}', throttle_duration_sec=2.0)

    # --- plans: quick checks here, the IK check in the worker thread ----------------------------
    def _on_plan(self, msg: TaskTrajectory) -> None:
        try:
            self._take_plan(msg)
        except Exception as exc:  # noqa: BLE001 - an exception would end the node
            self._reject(msg.header.stamp, f'internal error while checking the plan: {exc!r}')

    def _reject(self, stamp: Time, reason: str) -> None:
        text = f'trajectory rejected, nothing of it executes: {reason}'
        self.get_logger().warning(text)
        self.controller.report_rejection(stamp, text)

    def _refusal(self, msg: TaskTrajectory) -> Optional[str]:
        """Why control cannot take a plan now (before or after its check), or None."""
        c = self.controller
        if c.estop:
            return ('the emergency stop is engaged; release it (control/emergency_stop with '
                    'data: false) before sending a plan')
        if msg.header.frame_id not in ('', self.frame_id):
            return (f'the plan is in frame "{msg.header.frame_id}"; control takes plans in '
                    f'"{self.frame_id}"')
        if c.q is None or not c.fresh():
            return "no fresh joint states (watchdog): the arm's pose is unknown"
        if c.teleop.driving(c.last_stamp if c.last_stamp is not None else 0.0):
            return ('an operator is driving the arm (teleop/command); stop teleoperating (no '
                    'non-zero command for teleop_deadman_timeout, the arm at rest) before '
                    'sending a plan')
        return None

    def _take_plan(self, msg: TaskTrajectory) -> None:
        why = self._refusal(msg)
        if why:
            self._reject(msg.header.stamp, why)
            return
        c = self.controller
        self._jobs.put((msg, c.q.copy(), c.payload_kg, dataclasses.replace(self.config)))

    def _work(self) -> None:
        """The worker thread: validate plans one after the other, hand back the verdicts."""
        while not self._stop.is_set():
            try:
                job = self._jobs.get(timeout=0.5)
            except queue.Empty:
                continue
            if job is None:
                return
            msg, q_now, payload_kg, config = job
            try:
                ff = FeedForward(self.kin, payload_kg)
                result = validate(self.kin, msg.dims, msg.time_from_start, msg.positions,
                                  msg.velocities, msg.accelerations, q_now, config, ff.torque)
            except Exception as exc:  # noqa: BLE001 - report it as a refusal
                result = Validation(False, f'internal error while checking the plan: {exc!r}')
            self._results.put((msg, result))
            self._ready.trigger()

    def _on_checked(self) -> None:
        """Executor thread: apply the worker's verdicts."""
        while True:
            try:
                msg, result = self._results.get_nowait()
            except queue.Empty:
                return
            try:
                self._apply(msg, result)
            except Exception as exc:  # noqa: BLE001
                self._reject(msg.header.stamp, f'internal error while starting the plan: '
                             f'{exc!r}')

    def _apply(self, msg: TaskTrajectory, result: Validation) -> None:
        stamp = msg.header.stamp
        if not result.ok:
            self._reject(stamp, result.reason)
            return
        why = self._refusal(msg)  # things may have changed during the check
        if why:
            self._reject(stamp, why)
            return
        now = self.get_clock().now().nanoseconds * 1e-9
        start = to_seconds(stamp)
        if start == 0.0:
            start = now
        elif start < now:
            self.get_logger().warning(f"the plan's start {start:.3f} s is {now - start:.3f} s "
                                      'in the past: it starts now instead')
            start = now
        self.get_logger().info(f'trajectory {start:.3f}: {result.reason}')
        self.controller.execute(result.plan, start, stamp)

    def destroy_node(self):
        self._stop.set()
        self._jobs.put(None)
        if self._worker.is_alive():
            self._worker.join(timeout=2.0)
        return super().destroy_node()


def main(args=None) -> None:
    rclpy.init(args=args)
    executor = SingleThreadedExecutor()
    nodes = []
    code = 0
    try:
        controller = JointControllerNode()
        nodes.append(controller)
        nodes.append(TrajectoryFollowerNode(controller))
        for node in nodes:
            executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as exc:  # bad parameters at start-up: say which and why
        print(f'control_node: {exc}', file=sys.stderr)
        code = 2
    finally:
        for node in reversed(nodes):
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()
    if code:
        sys.exit(code)


if __name__ == '__main__':
    main()
