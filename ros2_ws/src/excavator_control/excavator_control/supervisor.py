"""Who commands the arm: plans, teleop, the e-stop, the watchdog and holding (no rclpy).

The joint controller node turns messages into calls of a Supervisor and its results into
messages; every decision is made here (docs/CONTROL.md explains them). Inputs, all with the sim
time `now` [s] at which they arrive:

- `joint_state(t, q, qd, now)`: a measurement stamped t [s] (0: unstamped), joints q [rad] and
  rates qd [rad/s] (None: not measured; then differenced from the previous measurement);
- `plan_refusal(now)`, `offer_plan(stamp, start, verdict, now)`, `reject(stamp, reason)`: a
  plan's verdict from follower.validate (a JointPlan or a refusal), or a refusal made before;
- `teleop_command(mode, velocity, stamp, now)`: an operator's rates, stamped in sim time;
- `emergency_stop(engage, now)`: engage (True) or release (False);
- `stop(now)`: control/stop: abort the plan or teleop, bring the arm to rest as the e-stop does,
  then command nothing (the brakes hold) until the next accepted plan (not latching: plans are
  taken, teleop may take over);
- `check_watchdog(now)`: the periodic check of the measurement's age;
- `protective_stop(reason, now)` / `field_clear(now)`: the protective field (protective.py)
  tripped while a plan ran: stop as control/stop does, and say why, until the field has been
  clear long enough; then 'stopped' (the brakes hold until the next plan).

Each returns an Output: the efforts to send (None: send nothing, so that the simulator's brakes
hold after its command timeout), the statuses to publish in order (the state and a sentence for
a person), the lines to log, and for the e-stop the answer to the request. `status` is the
current status for the periodic heartbeat.

States: idle (no joint state yet, or settling: at start-up and when joint states come back
after the watchdog, nothing is commanded until the arm is at rest; see SupervisorConfig),
holding, executing, done (holding the plan's last point), rejected (the last plan was refused;
holding), teleop, watchdog, estop, stopped (control/stop: brought to rest, then nothing
commanded), protective (the same, because something entered the arm's field; until it is
clear). The node publishes each with its ControlStatus constant (the same name in capitals).
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any, Dict, List, Optional, Sequence

import numpy as np

from .follower import JointPlan, Validation
from .pid import JointController, PidGains
from .teleop_reference import command_problem, TeleopConfig, TeleopReference

# A step longer than this [s] between joint states does not integrate (a stall, not a period).
MAX_DT = 0.1
STATES = ('idle', 'holding', 'executing', 'done', 'rejected', 'teleop', 'watchdog', 'estop',
          'stopped', 'protective')


@dataclass
class SupervisorConfig:
    """Fault handling; units in brackets."""

    watchdog_timeout: float = 0.1   # [s] of sim time without a fresh joint state: stop commanding
    estop_stop_time: float = 0.5    # [s] longest damping to rest after an e-stop
    estop_rest_speed: float = 0.01  # [rad/s] joint speed that counts as at rest
    # [s] of sim time: at start-up, and when joint states come back after the watchdog, the arm
    # is held only once every joint has stayed within estop_rest_speed * settle_window [rad]
    # for this long; until then nothing is commanded and the brakes hold. (Taking hold of an
    # arm still coasting, as a control restarted mid-swing finds it, would pull it back to
    # where it was first measured: up to 1.8 m of pivot travel, measured.)
    settle_window: float = 0.2


@dataclass
class Status:
    """What control/status says. plan_stamp: the header stamp of the plan it is about, as the
    node passed it in (None: no plan yet)."""

    state: str
    message: str
    plan_stamp: Any = None
    progress: float = 0.0                                     # [0, 1]
    tracking_error: np.ndarray = field(default_factory=lambda: np.zeros(4))  # [m, m, m, rad]
    tracking_rms: float = 0.0   # [m] pivot error RMS over the plan, once it is done (else 0)
    tracking_max: float = 0.0   # [m] largest pivot error over the plan, once it is done


@dataclass
class Note:
    """A line for the node's log. throttle: a warning that may repeat at every joint state."""

    level: str   # 'info', 'warning' or 'error'
    text: str
    throttle: bool = False


@dataclass
class Output:
    """What one input leads to."""

    command: Optional[np.ndarray] = None   # [N*m] efforts in joint order; None: send nothing
    statuses: List[Status] = field(default_factory=list)
    notes: List[Note] = field(default_factory=list)
    answer: str = ''                       # the reply to a request (the e-stop, the stop)


def _cm(metres: float) -> str:
    return f'{metres * 100.0:.1f} cm'


ESTOP_REFUSAL = ('the emergency stop is engaged; release it (control/emergency_stop with '
                 'data: false) before sending a plan')
WATCHDOG_REFUSAL = "no fresh joint states (watchdog): the arm's pose is unknown"
SETTLE_REFUSAL = ('the arm is still coming to rest under the brakes (control takes hold of it '
                  'once it is at rest; a control that just started or whose joint states just '
                  'came back); send the plan once control/status says holding')
TELEOP_REFUSAL = ('an operator is driving the arm (teleop/command); stop teleoperating (no '
                  'non-zero command for teleop_deadman_timeout, the arm at rest) before sending '
                  'a plan')


class Supervisor:
    """The arbitration between plan, teleop, e-stop, watchdog and hold, and the control law.

    kin: an ExcavatorKinematics (not shared with another thread); gains and payload_kg [kg]
    for the JointController (`control`); teleop_config for the TeleopReference (`teleop`);
    config: SupervisorConfig. The three may be changed while running (new gains through
    control.pid.set_gains, the payload through control.feed_forward.set_payload).
    """

    def __init__(self, kin, gains: PidGains, payload_kg: float = 0.0,
                 teleop_config: Optional[TeleopConfig] = None,
                 config: Optional[SupervisorConfig] = None):
        self.kin = kin
        self.control = JointController(kin, gains, payload_kg)
        self.teleop = TeleopReference(kin, teleop_config)
        self.config = config or SupervisorConfig()
        # Measurement.
        self.q: Optional[np.ndarray] = None
        self.qd: Optional[np.ndarray] = None
        self.last_stamp: Optional[float] = None  # [s] sim time of the newest joint state
        # Reference.
        self.hold_q: Optional[np.ndarray] = None   # None with q known: settling (see below)
        self._hold_task = None  # (hold_q, its FK)
        self._settle: List[tuple] = []   # (t, q) of the settle window
        self._settle_why = 'at start-up'
        self._settle_said = False
        self.plan: Optional[JointPlan] = None
        self.plan_start = 0.0  # [s] sim time of the plan's t = 0
        self._stats: Dict[str, float] = {}
        # Status.
        self.status = Status('idle', 'waiting for joint_states')
        # Faults.
        self.watchdog_tripped = False
        self.estop = False
        self.estop_commanding = False
        self.estop_time = 0.0
        self.stopped = False        # control/stop: no commands (once at rest) until a plan
        self.stop_commanding = False
        self.stop_time = 0.0
        self.protective = False     # stopped by the protective field, not yet clear
        self._ignored_teleop = ''  # why teleop commands are ignored (said once per reason)
        self._teleop_key = None    # what the teleop status last said
        self._out = Output()

    # --- small helpers ------------------------------------------------------------------------
    @property
    def state(self) -> str:
        return self.status.state

    @property
    def settling(self) -> bool:
        """Waiting for the arm to come to rest before holding it (at start-up, or joint states
        back after the watchdog): nothing is commanded, plans and teleop are refused."""
        return self.q is not None and self.hold_q is None and not self.estop and \
            not self.stopped

    @property
    def payload_kg(self) -> float:
        return self.control.feed_forward.payload_kg

    def _begin(self) -> Output:
        self._out = Output()
        return self._out

    def _say(self, level: str, text: str, throttle: bool = False) -> None:
        self._out.notes.append(Note(level, text, throttle))

    def _snapshot(self) -> Status:
        s = self.status
        return Status(s.state, s.message, s.plan_stamp, s.progress, s.tracking_error.copy(),
                      s.tracking_rms, s.tracking_max)

    def _set_state(self, state: str, message: str, plan_stamp: Any = None) -> None:
        self.status.state = state
        self.status.message = message
        if plan_stamp is not None:
            self.status.plan_stamp = plan_stamp
        self._out.statuses.append(self._snapshot())

    def fresh(self, now: float) -> bool:
        """True when the newest joint state is within watchdog_timeout of sim time now [s]."""
        return self.last_stamp is not None and \
            now - self.last_stamp <= self.config.watchdog_timeout

    def _abort(self, why: str) -> str:
        """Drop the plan or the teleop session in progress; return a clause for the status."""
        if self.teleop.active:
            self.teleop.stop()
            self._say('warning', f'teleop ended: {why}')
            return '; teleop ended'
        if self.plan is None:
            return ''
        self.plan = None
        progress = 100.0 * self.status.progress
        self._say('warning', f'trajectory aborted at {progress:.0f} %: {why}')
        return f'; the trajectory was aborted at {progress:.0f} %'

    # --- plans ----------------------------------------------------------------------------------
    def plan_refusal(self, now: float, layout: Optional[str] = None) -> Optional[str]:
        """Why control cannot take a plan now [s], or None.

        layout: what the node found wrong with the plan's message itself (its frame), or None;
        only the e-stop's refusal comes before it.
        """
        if self.estop:
            return ESTOP_REFUSAL
        if layout:
            return layout
        if self.q is None or not self.fresh(now):
            return WATCHDOG_REFUSAL
        if self.settling:
            return SETTLE_REFUSAL
        if self.teleop.driving(self.last_stamp if self.last_stamp is not None else 0.0):
            return TELEOP_REFUSAL
        return None

    def reject(self, stamp: Any, reason: str) -> Output:
        """A refused plan (stamp: its header stamp): nothing of it executes."""
        self._begin()
        self._reject(stamp, reason)
        return self._out

    def _reject(self, stamp: Any, reason: str) -> None:
        text = f'trajectory rejected, nothing of it executes: {reason}'
        self._say('warning', text)
        if self.status.state in ('holding', 'done', 'rejected'):
            self._set_state('rejected', text, stamp)
            return
        # Executing, stopped, or in a fault: say it once, then go on reporting what control does.
        saved = self._snapshot()
        self._set_state('rejected', text, stamp)
        self.status = saved

    def offer_plan(self, stamp: Any, start: float, verdict: Validation, now: float,
                   layout: Optional[str] = None) -> Output:
        """A checked plan: run it, or refuse it (by its verdict, or what changed meanwhile).

        start [s]: the sim time of its t = 0 (the header stamp; 0: now; in the past: now);
        layout: as in plan_refusal.
        """
        self._begin()
        if not verdict.ok:
            self._reject(stamp, verdict.reason)
            return self._out
        why = self.plan_refusal(now, layout)  # things may have changed during the check
        if why:
            self._reject(stamp, why)
            return self._out
        if start == 0.0:
            start = now
        elif start < now:
            self._say('warning', f"the plan's start {start:.3f} s is {now - start:.3f} s in the "
                      'past: it starts now instead')
            start = now
        self._say('info', f'trajectory {start:.3f}: {verdict.reason}')
        self._execute(verdict.plan, start, stamp)
        return self._out

    def _execute(self, plan: JointPlan, start: float, stamp: Any) -> None:
        """Run plan with its t = 0 at sim time start [s]; replaces a plan in progress."""
        replaced = self.plan is not None
        if self.teleop.active:
            self.teleop.stop()
        stopped = self.stopped
        self.stopped = self.stop_commanding = False
        self.protective = False
        self.plan = plan
        self.plan_start = start
        self.status.progress = 0.0
        self.status.tracking_rms = self.status.tracking_max = 0.0
        self._stats = {'n': 0, 'sq': 0.0, 'max': 0.0, 'pitch': 0.0}
        what = 'replacing the one in progress' if replaced else \
            'from the stopped arm' if stopped else 'from the held pose'
        self._set_state('executing', f'executing a {plan.end - plan.start:.2f} s trajectory '
                        f'({plan.points} points) starting at t = {start:.3f} s, {what}', stamp)

    def _finish(self, err: np.ndarray) -> None:
        self.hold_q = self.plan.final_q
        self.plan = None
        self.status.progress = 1.0
        s = self._stats
        rms = math.sqrt(s['sq'] / s['n']) if s['n'] else float('nan')
        self.status.tracking_rms, self.status.tracking_max = rms, s['max']
        text = (f'trajectory done: tracking error RMS {_cm(rms)}, max {_cm(s["max"])}, final '
                f'{_cm(float(np.linalg.norm(err[:3])))}; bucket pitch max '
                f'{math.degrees(s["pitch"]):.2f} deg; holding its last point')
        self._say('info', text)
        self._set_state('done', text)

    # --- the control loop -----------------------------------------------------------------------
    def joint_state(self, t: float, q: Sequence[float], qd: Optional[Sequence[float]],
                    now: float) -> Output:
        """One measurement: t [s] its stamp (0: unstamped, taken as now), q [rad], qd [rad/s]."""
        out = self._begin()
        cfg = self.config
        if t == 0.0:
            t = now  # unstamped: take it as current
        q = np.asarray(q, dtype=float)
        if qd is not None:
            qd = np.asarray(qd, dtype=float)
        elif self.q is not None and self.last_stamp is not None and t > self.last_stamp:
            qd = (q - self.q) / (t - self.last_stamp)
        else:
            qd = np.zeros(4)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
            self._say('warning', f'joint_states ignored: positions {q} or velocities {qd} are '
                      'not finite', throttle=True)
            return out
        if self.last_stamp is not None and t < self.last_stamp - 1e-6:
            note = self._abort('sim time jumped back')
            self._say('warning', f'sim time jumped back from {self.last_stamp:.3f} s to '
                      f'{t:.3f} s (simulator reset?): holding the measured pose')
            self.last_stamp = None
            self.hold_q = q.copy()
            self.control.pid.reset()
            self.stopped = self.stop_commanding = False  # a new world: hold it
            if not self.estop:
                self._set_state('holding', 'sim time jumped back (simulator reset?): holding '
                                f'the measured pose{note}')
        dt = t - self.last_stamp if self.last_stamp is not None else 0.0
        if now - t > cfg.watchdog_timeout:
            return out  # stale; the watchdog check reports it
        if dt > cfg.watchdog_timeout and not self.watchdog_tripped:
            # A gap that the periodic check did not see (its timer ran after this sample, as
            # when a cut link comes back): the brakes have had the arm since, so it is a trip
            # all the same; the plan must not go on from where it would be by now.
            self._trip_watchdog(dt)
        self.q, self.qd, self.last_stamp = q, qd, t
        if self.watchdog_tripped:
            self.watchdog_tripped = False
            self.hold_q = q.copy()
            if self.stopped and not self.estop:  # the stop stays: the brakes go on holding
                self._set_state('stopped', 'joint states are back; still stopped (control/'
                                'stop): nothing is commanded until the next plan')
            elif not self.estop:  # held where the brakes stopped it, once it is at rest there
                self.hold_q = None
                self._begin_settle('joint states are back')
            self._say('info', 'joint states are back' + (
                '; still stopped' if self.stopped else '' if self.estop else
                '; the arm is held once it is at rest'))
            dt = 0.0
        if self.settling:
            if not self._settled(t, q):
                return out   # nothing commanded: the brakes hold
            self.hold_q = q.copy()
            self._set_state('holding', f'{self._settle_why}: holding the pose where the arm '
                            f'came to rest {np.array2string(q, precision=3)} rad')
        if not 0.0 < dt <= MAX_DT:
            dt = 0.0
        if self.estop:
            self._estop_step(q, qd, t)
        elif self.stopped:
            self._stop_step(q, qd, t)
        elif self.teleop.active:
            self._teleop_step(q, qd, t, dt)
        else:
            self._plan_or_hold_step(q, qd, t, dt)
        return out

    def _begin_settle(self, why: str) -> None:
        self._settle, self._settle_why, self._settle_said = [], why, False

    def _settled(self, t: float, q: np.ndarray) -> bool:
        """Settling: add the measurement at t [s]; True once every joint has stayed within
        estop_rest_speed * settle_window [rad] over the last settle_window of sim time (a mean
        speed: under the brakes a full bucket makes the joints jitter at up to 0.04 rad/s about
        a pose that holds within millimetres). Says once what it waits for."""
        cfg = self.config
        w = self._settle
        w.append((t, q.copy()))
        while len(w) > 1 and w[1][0] <= t - cfg.settle_window:
            w.pop(0)
        span = np.ptp(np.array([x[1] for x in w]), axis=0)
        limit = cfg.estop_rest_speed * cfg.settle_window
        if t - w[0][0] >= cfg.settle_window - 1e-9 and np.all(span <= limit):
            self._settle = []
            return True
        if not self._settle_said:
            self._settle_said = True
            text = (f'{self._settle_why}: waiting for the arm to come to rest (every joint within '
                    f'{limit:g} rad over {cfg.settle_window:g} s of sim time) before holding it; '
                    'nothing is commanded meanwhile, the brakes hold')
            self._say('info', text)
            self._set_state('idle', text)
        return False

    def _plan_or_hold_step(self, q: np.ndarray, qd: np.ndarray, t: float, dt: float) -> None:
        zero = np.zeros(4)
        if self.plan is None:
            self._out.command = self.control.command(self.hold_q, zero, zero, q, qd, dt).tau
            # Holding: the error against the hold pose (whose FK is computed once).
            if self._hold_task is None or self._hold_task[0] is not self.hold_q:
                self._hold_task = (self.hold_q, self.kin.fk(self.hold_q))
            err = self._hold_task[1] - self.kin.fk(q)
            err[3] = math.remainder(err[3], 2.0 * math.pi)
            self.status.tracking_error = err
            return
        ref = self.plan.sample(t - self.plan_start)
        self._out.command = self.control.command(ref.q, ref.qd, ref.qdd, q, qd, dt,
                                                 ref.effort).tau
        err = ref.task - self.kin.fk(q)
        err[3] = math.remainder(err[3], 2.0 * math.pi)
        self.status.tracking_error = err
        self.status.progress = ref.progress
        if t >= self.plan_start + self.plan.start:
            s = self._stats
            e = float(np.linalg.norm(err[:3]))
            s['n'] += 1
            s['sq'] += e * e
            s['max'] = max(s['max'], e)
            s['pitch'] = max(s['pitch'], abs(err[3]))
        if ref.finished:
            self._finish(err)

    def _estop_step(self, q: np.ndarray, qd: np.ndarray, t: float) -> None:
        """Damp the arm to rest at the measured pose, then stop commanding (brakes)."""
        if self.estop_commanding:
            self.estop_commanding = self._rest_step(q, qd, t, self.estop_time, 'emergency stop')

    def _stop_step(self, q: np.ndarray, qd: np.ndarray, t: float) -> None:
        """control/stop: as the e-stop, then nothing until the next plan."""
        self.hold_q = q  # where an operator's teleop would start from
        if self.stop_commanding:
            self.stop_commanding = self._rest_step(q, qd, t, self.stop_time, 'stop')

    def _rest_step(self, q: np.ndarray, qd: np.ndarray, t: float, since: float,
                   what: str) -> bool:
        """Command the arm to rest at the measured pose (zero velocity reference), begun at sim
        time `since` [s]. Returns False once it is at rest or estop_stop_time has passed: then
        this was the last command, and the brakes hold after the simulator's timeout."""
        at_rest = bool(np.all(np.abs(qd) <= self.config.estop_rest_speed))
        going_on = not (at_rest or t - since >= self.config.estop_stop_time)
        if not going_on:
            self._say('info', f'{what}: arm {"at rest" if at_rest else "still moving"} '
                      f'after {t - since:.2f} s; no more commands, the brakes hold')
        zero = np.zeros(4)
        # The last command holds gravity at rest; the simulator keeps it until its brakes engage.
        self._out.command = self.control.command(q, zero, zero, q, qd, 0.0).tau
        return going_on

    # --- teleoperation --------------------------------------------------------------------------
    def _ignore_teleop(self, key: str, text: str) -> None:
        """Say once (per reason, until a command is taken again) why commands are ignored."""
        if key != self._ignored_teleop:
            self._ignored_teleop = key
            self._say('warning', f'teleop commands ignored: {text}')

    def teleop_command(self, mode: str, velocity: Sequence[float], stamp: float,
                       now: float) -> Output:
        """An operator's command: mode 'joint' or 'task', 4 rates, its stamp [s]."""
        self._begin()
        velocity = np.asarray(velocity, dtype=float)
        why = command_problem(mode, velocity)
        if why:
            self._ignore_teleop('bad', why)
            return self._out
        timeout = self.teleop.config.deadman_timeout
        if abs(now - stamp) > timeout:
            self._ignore_teleop('stale', f'a command stamped {stamp:.3f} s arrived at sim time '
                                f'{now:.3f} s, more than teleop_deadman_timeout {timeout:g} s '
                                'apart; stamp commands with sim time (use_sim_time)')
            return self._out
        if self.estop:
            self._ignore_teleop('estop', 'the emergency stop is engaged; release it '
                                '(control/emergency_stop with data: false) to drive again')
            return self._out
        if self.q is None or self.watchdog_tripped or not self.fresh(now):
            self._ignore_teleop('watchdog', 'no fresh joint states: the arm cannot be driven')
            return self._out
        if self.settling:
            self._ignore_teleop('settling', 'the arm is still coming to rest under the brakes; '
                                'drive it once control/status says holding')
            return self._out
        self._ignored_teleop = ''
        if self.teleop.active:
            self.teleop.command(mode, velocity, now)
            return self._out
        if not np.any(velocity != 0.0):
            return self._out  # zero commands never take over
        zero = np.zeros(4)
        if self.plan is not None:
            ref = self.plan.sample(self.last_stamp - self.plan_start)
            q0, qd0 = ref.q, ref.qd
            note = self._abort('an operator took over (teleop/command)')
            note = note.replace('; the trajectory was aborted', ', aborting the trajectory')
        else:
            q0, qd0, note = self.hold_q, zero, ''
        if self.stopped:  # an operator takes the stopped arm from where it is
            self.stopped = self.stop_commanding = False
            q0 = self.q.copy()
        self.teleop.start(q0, qd0, self.last_stamp)
        self.teleop.command(mode, velocity, now)
        self._teleop_key = None
        self.status.progress = 0.0
        self._say('info', f'teleop: an operator drives the arm in {mode} mode{note}')
        self._set_state('teleop', f'teleop: driving in {mode} mode{note}')
        return self._out

    def _teleop_step(self, q: np.ndarray, qd: np.ndarray, t: float, dt: float) -> None:
        r = self.teleop.step(t, q, dt)
        self._out.command = self.control.command(r.q, r.qd, r.qdd, q, qd, dt).tau
        err = self.kin.fk(r.q) - self.kin.fk(q)
        err[3] = math.remainder(err[3], 2.0 * math.pi)
        self.status.tracking_error = err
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
            self._say('info', text)
            self._set_state('holding', text)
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
            self._set_state('teleop', text)

    # --- faults ---------------------------------------------------------------------------------
    def check_watchdog(self, now: float) -> Output:
        """Trip when the newest joint state is older than watchdog_timeout at sim time now."""
        self._begin()
        if self.last_stamp is None or self.watchdog_tripped:
            return self._out
        age = now - self.last_stamp
        if age <= self.config.watchdog_timeout:
            return self._out
        self._trip_watchdog(age)
        return self._out

    def _trip_watchdog(self, age: float) -> None:
        limit = self.config.watchdog_timeout
        self.watchdog_tripped = True
        self.stop_commanding = False  # a stop in progress: the brakes have the arm now
        note = self._abort('watchdog')
        text = (f'watchdog: the newest joint state is {age:.3f} s old (limit {limit:g} s of sim '
                f'time): no commands, the brakes hold{note}; fresh joint states bring back '
                'holding')
        self._say('error', text)
        if not self.estop:
            self._set_state('watchdog', text)

    def emergency_stop(self, engage: bool, now: float) -> Output:
        """Engage (True) or release (False) the emergency stop at sim time now [s].

        The answer to the request is in the output's `answer`.
        """
        out = self._begin()
        if engage:
            if self.estop:
                out.answer = 'the emergency stop was already engaged'
                return out
            # A settling arm is the brakes' already: nothing to damp.
            self.estop_commanding = self.q is not None and self.fresh(now) and \
                not self.settling
            self.estop = True
            self.estop_time = self.last_stamp if self.last_stamp is not None else now
            note = self._abort('emergency stop')
            out.answer = (f'emergency stop engaged at t = {now:.3f} s: the arm is brought to '
                          f'rest, then commands stop and the brakes hold{note}; plans are refused '
                          'until it is released (data: false)')
            self._say('warning', out.answer)
            self._set_state('estop', out.answer)
            return out
        if not self.estop:
            out.answer = 'the emergency stop was not engaged; nothing to release'
            return out
        self.estop = False
        self.estop_commanding = False
        self.stopped = self.stop_commanding = False  # the release holds, as it says
        self.hold_q = self.q.copy() if self.q is not None else None
        if self.watchdog_tripped or self.q is None:
            out.answer = ('emergency stop released; no fresh joint states, so nothing is '
                          'commanded until they come')
            self._set_state('watchdog' if self.watchdog_tripped else 'idle', out.answer)
        else:
            out.answer = (f'emergency stop released at t = {now:.3f} s: holding the pose the '
                          'arm is in')
            self._set_state('holding', out.answer)
        self._say('info', out.answer)
        return out

    def stop(self, now: float) -> Output:
        """control/stop at sim time now [s]: abort the plan or the teleop session, bring the arm
        to rest at the measured pose as the e-stop does, then command nothing, so that the
        brakes hold, until the next accepted plan (or an operator's teleop). Unlike the e-stop
        it does not latch: plans are not refused. The answer is in the output's `answer`.
        """
        out = self._begin()
        if self.estop:
            out.answer = ('the emergency stop is engaged: the arm is stopped already (nothing is '
                          'commanded once it is at rest)')
            return out
        if self.q is None:
            out.answer = 'no joint states yet: nothing is commanded, nothing to stop'
            return out
        if self.stopped:
            out.answer = ('already stopped: nothing is commanded once the arm is at rest, the '
                          'brakes hold until the next plan')
            return out
        self.stop_commanding = not self.watchdog_tripped and self.fresh(now) and \
            not self.settling
        self.stopped = True
        self.stop_time = self.last_stamp if self.last_stamp is not None else now
        note = self._abort('stop (control/stop)')
        if self.watchdog_tripped:
            out.answer = (f'stopped at t = {now:.3f} s: no fresh joint states, so nothing is '
                          'commanded; it stays stopped when they come back, until the next plan')
            self._say('warning', out.answer)
            return out  # the watchdog's state stays on the wire: the fault comes first
        out.answer = (f'stopped at t = {now:.3f} s: the arm is brought to rest, then commands '
                      f'stop and the brakes hold{note}; the next accepted plan moves it again')
        self._say('warning', out.answer)
        self._set_state('stopped', out.answer)
        return out

    # --- the protective field -----------------------------------------------------------------
    def protective_stop(self, reason: str, now: float) -> Output:
        """The protective field tripped at sim time now [s] (reason: a sentence). A running plan
        is aborted and the arm brought to rest as control/stop does; then nothing is commanded
        (the brakes hold) and the state is 'protective' until field_clear. Only plans are
        stopped: an operator on teleop, the e-stop and the watchdog come first."""
        out = self._begin()
        if self.estop or self.watchdog_tripped or self.plan is None or self.protective:
            return out
        self.stopped = True
        self.protective = True
        self.stop_commanding = self.fresh(now)
        self.stop_time = self.last_stamp if self.last_stamp is not None else now
        note = self._abort(reason)
        out.answer = f'{reason}{note}; the arm is brought to rest, then the brakes hold'
        self._say('warning', out.answer)
        self._set_state('protective', out.answer)
        return out

    def field_clear(self, clear_for: float, now: float) -> Output:
        """The field has been clear for clear_for [s] of sim time: a protective stop ends in
        'stopped' (the brakes hold until the next plan, which the load asks for)."""
        out = self._begin()
        if not self.protective:
            return out
        self.protective = False
        if self.stopped and self.state == 'protective':
            out.answer = (f'protective stop cleared at t = {now:.3f} s: the field has been clear '
                          f'for {clear_for:.1f} s; the brakes hold until the next plan')
            self._say('info', out.answer)
            self._set_state('stopped', out.answer)
        return out
