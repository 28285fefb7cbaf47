"""Tests of the control supervisor: every state and transition, in sim time (no ROS).

The arm is simulated as well as these tests need: a joint state every 10 ms of sim time at the
pose the test gives (or, with `follow`, exactly at the supervisor's reference), and `now` is the
sim time at which each input arrives. `kin` is the shared fixture (conftest.py at the root).

Transitions covered (from -> to: the test):
    idle -> holding: test_idle_until_the_first_joint_state_then_holding
    idle (settling a moving arm) -> holding:
        test_a_control_started_on_a_moving_arm_waits_for_the_brakes_then_holds_the_rest_pose
    idle -> estop -> idle: test_emergency_stop_before_any_joint_state
    holding -> executing -> done: test_a_plan_executes_and_ends_done_holding_its_last_point
    executing -> executing: test_a_plan_replaces_the_plan_in_progress
    holding, done, rejected -> rejected: test_a_refused_plan_while_holding_or_done_is_rejected
    rejected -> executing: test_a_refused_plan_while_holding_or_done_is_rejected
    executing -> (rejected once) -> executing: test_a_refused_plan_leaves_a_plan_in_progress_alone
    holding, done, rejected -> teleop: test_teleop_takes_over_from_holding_done_and_rejected
    executing -> teleop: test_teleop_takes_over_a_plan_bumplessly
    teleop -> (plan refused) -> teleop: test_plans_are_refused_while_the_operator_drives
    teleop -> executing: test_plans_are_refused_while_the_operator_drives
    teleop -> holding: test_the_deadman_brings_the_arm_to_rest_and_holds
    executing, teleop -> watchdog -> idle -> holding: test_watchdog_trips_and_recovers
    executing -> estop -> holding: test_emergency_stop_brings_to_rest_then_stops_commanding
    teleop -> estop: test_emergency_stop_ends_teleop_and_ignores_commands
    watchdog -> estop -> watchdog: test_emergency_stop_during_a_watchdog
    executing, teleop -> holding: test_sim_time_jumping_back_drops_the_plan_and_holds
    executing -> stopped -> executing: test_stop_brings_to_rest_then_stops_commanding_until_a_plan
    stopped -> (rejected once) -> stopped: the same
    holding, teleop -> stopped -> teleop: test_stop_from_holding_and_teleop_then_teleop_takes_over
    stopped -> watchdog -> stopped: test_a_stop_survives_a_watchdog
    stopped -> estop -> holding: test_stop_during_and_before_an_emergency_stop
    stopped -> holding: test_sim_time_jumping_back_drops_the_plan_and_holds (stopped)
    executing -> protective -> stopped -> executing:
        test_a_protective_stop_brings_to_rest_until_clear_then_a_plan_moves_again
    holding, estop -> (no protective stop):
        test_a_protective_stop_needs_a_running_plan_and_yields_to_the_estop
"""
import math

from excavator_control.follower import DIMS, FollowerConfig, validate, Validation
from excavator_control.pid import PidGains
from excavator_control.supervisor import ESTOP_REFUSAL, MAX_DT, Supervisor, SupervisorConfig
from excavator_control.supervisor import SETTLE_REFUSAL, TELEOP_REFUSAL, WATCHDOG_REFUSAL
from excavator_control.teleop_reference import TeleopConfig
import numpy as np
import pytest

Q0 = np.array([0.0, -0.6, 1.5, 2.2])
T0 = 100.0        # [s] sim time of the first joint state
PERIOD = 0.01     # [s] between joint states
CONFIG = dict(watchdog_timeout=0.1, estop_stop_time=0.5, estop_rest_speed=0.01)
GAINS = PidGains.from_lists([4.0e6, 1.2e7, 6.0e6, 8.0e5], [8.0e6, 4.8e7, 2.4e7, 3.2e6],
                            [1.5e6, 2.5e6, 6.0e5, 5.0e4], [4.0e4, 3.0e5, 1.0e5, 4.0e4])
ZERO = np.zeros(4)
SWING = np.array([0.3, 0.0, 0.0, 0.0])  # [rad/s] a joint-mode teleop command


class Arm:
    """The measured arm and the clock: feeds the supervisor a joint state every PERIOD."""

    def __init__(self, sup: Supervisor, q=Q0, t: float = T0):
        self.sup = sup
        self.q = np.array(q, dtype=float)
        self.qd = np.zeros(4)
        self.t = t  # [s] the newest joint state's stamp; also "now" unless told otherwise

    def tick(self, n: int = 1, follow: bool = False, latency: float = 0.0):
        """n joint states; with follow the arm is where the reference was. Returns the outputs."""
        outs = []
        for _ in range(n):
            self.t = round(self.t + PERIOD, 9)
            outs.append(self.sup.joint_state(self.t, self.q, self.qd, self.t + latency))
            if follow:
                self._follow()
        return outs

    def settle(self, limit: int = 100):
        """Joint states at the pose until the supervisor holds it; returns the outputs."""
        outs = []
        while self.sup.state != 'holding':
            assert len(outs) < limit, states(outs)
            outs += self.tick()
        return outs

    def _follow(self) -> None:
        sup = self.sup
        if sup.teleop.active:
            self.q, self.qd = sup.teleop.q.copy(), sup.teleop.qd.copy()
        elif sup.plan is not None:
            ref = sup.plan.sample(self.t - sup.plan_start)
            self.q, self.qd = ref.q.copy(), ref.qd.copy()

    def teleop(self, velocity=SWING, mode: str = 'joint', stamp: float = None, now: float = None):
        return self.sup.teleop_command(mode, velocity, self.t if stamp is None else stamp,
                                       self.t if now is None else now)

    def drive(self, n: int, velocity=SWING, mode: str = 'joint'):
        """n joint states, each after a teleop command (an operator holding a key)."""
        outs = []
        for _ in range(n):
            outs.append(self.teleop(velocity, mode))
            outs += self.tick(follow=True)
        return outs


def states(outs) -> list:
    return [s.state for out in outs for s in out.statuses]


def notes(outs) -> str:
    return '\n'.join(n.text for out in outs for n in out.notes)


def make_plan(kin, q_start, t_end: float = 1.0, dz: float = 0.2, n: int = 101) -> Validation:
    """A checked plan: the pivot rises dz [m] in t_end [s] (minimum jerk) from q_start's pose."""
    start = kin.fk(q_start)
    t = np.linspace(0.0, t_end, n)
    s = (t / t_end)[:, None]
    goal = start + np.array([0.0, 0.0, dz, 0.0])
    p = start + (goal - start) * (10 * s**3 - 15 * s**4 + 6 * s**5)
    v = (goal - start) * (30 * s**2 - 60 * s**3 + 30 * s**4) / t_end
    a = (goal - start) * (60 * s - 180 * s**2 + 120 * s**3) / t_end**2
    verdict = validate(kin, list(DIMS), t, p.ravel(), v.ravel(), a.ravel(), q_start,
                       FollowerConfig())
    assert verdict.ok, verdict.reason
    return verdict


@pytest.fixture()
def sup(kin):
    return Supervisor(kin, GAINS, 0.0, TeleopConfig(), SupervisorConfig(**CONFIG))


@pytest.fixture()
def arm(sup):
    """An arm at Q0 whose first joint state the supervisor has taken: holding."""
    a = Arm(sup)
    a.settle()
    return a


def start_plan(arm: Arm, kin, stamp='plan-1', lead: float = 0.0, **kw):
    verdict = make_plan(kin, arm.q, **kw)
    out = arm.sup.offer_plan(stamp, arm.t + lead, verdict, arm.t)
    assert states([out]) == ['executing'], notes([out])
    return verdict, out


# --- idle and holding ----------------------------------------------------------------------------
def test_idle_until_the_first_joint_state_then_holding(sup):
    assert sup.status.state == 'idle' and 'waiting for joint_states' in sup.status.message
    assert sup.plan_refusal(T0) == WATCHDOG_REFUSAL
    assert not sup.check_watchdog(T0 + 5.0).statuses  # nothing to trip on yet
    out = sup.teleop_command('joint', SWING, T0, T0)
    assert not out.statuses and 'no fresh joint states' in notes([out])
    arm = Arm(sup)
    outs = arm.settle()
    # settle_window (0.2 s) at rest first, commanding nothing, saying so once.
    assert states(outs) == ['idle', 'holding'], states(outs)
    assert 'waiting for the arm to come to rest' in outs[0].statuses[0].message
    assert all(o.command is None for o in outs[:-1]) and len(outs) == 21
    assert sup.plan_refusal(arm.t - PERIOD) is None
    out = outs[-1]
    assert 'at start-up' in out.statuses[0].message
    # The first command holds the measured pose: at rest there, only gravity (0 kg payload).
    assert out.command == pytest.approx(sup.control.feed_forward.gravity(Q0), rel=1e-9)
    # Holding goes on without new statuses; the PID pulls the arm back to the held pose.
    arm.q = Q0 + np.array([0.0, 0.01, 0.0, 0.0])
    out = arm.tick(5)[-1]
    assert not states(arm.tick(5)) and out.command[1] < sup.control.feed_forward.gravity(Q0)[1]
    assert sup.status.tracking_error[2] != 0.0  # the FK error against the hold pose
    assert sup.plan_refusal(arm.t) is None


def test_a_control_started_on_a_moving_arm_waits_for_the_brakes_then_holds_the_rest_pose(sup):
    """A control restarted mid-swing (or joint states back while the arm coasts): taking hold
    at once would pull the arm back to its first measured pose (up to 1.8 m of pivot travel,
    measured in the real scene). It commands nothing, refuses plans and teleop, and takes hold
    only where the arm has come to rest, also through the jitter of a braked full bucket."""
    arm = Arm(sup, q=Q0)
    arm.qd = np.array([0.6, 0.0, 0.0, 0.0])
    outs = []
    for _ in range(15):                    # coasting at 0.6 rad/s for 0.15 s
        arm.q = arm.q + arm.qd * PERIOD
        outs += arm.tick()
    assert states(outs) == ['idle'] and all(o.command is None for o in outs)
    assert sup.plan_refusal(arm.t) == SETTLE_REFUSAL
    assert 'coming to rest' in notes([arm.teleop(SWING)]) and not sup.teleop.active
    sup.emergency_stop(True, arm.t)   # the brakes have it already: nothing to damp
    assert not sup.estop_commanding and arm.tick()[0].command is None
    sup.emergency_stop(False, arm.t)
    assert sup.state == 'holding'           # the e-stop's release holds, as it says
    sup2 = Supervisor(sup.kin, GAINS, 0.0, TeleopConfig(), SupervisorConfig(**CONFIG))
    arm = Arm(sup2, q=arm.q, t=arm.t)
    arm.qd = np.array([0.6, 0.0, 0.0, 0.0])
    for _ in range(10):
        arm.q = arm.q + arm.qd * PERIOD
        assert arm.tick()[0].command is None
    rest = arm.q.copy()
    rng = np.random.default_rng(3)
    outs = []
    for k in range(40):                     # braked: jitter of up to 0.04 rad/s about rest
        arm.qd = rng.uniform(-0.04, 0.04, 4)
        arm.q = rest + rng.uniform(-3e-4, 3e-4, 4)
        outs += arm.tick()
        if sup2.state == 'holding':
            break
    assert states(outs) == ['holding'] and len(outs) == 21, states(outs)
    assert np.abs(sup2.hold_q - rest).max() <= 3e-4 and outs[-1].command is not None
    assert 'holding the pose where the arm came to rest' in outs[-1].statuses[0].message
    assert sup2.plan_refusal(arm.t) is None


def test_unstamped_and_velocity_free_joint_states(sup):
    """Stamp 0 is taken as now; missing velocities are differenced from the previous state."""
    out = sup.joint_state(0.0, Q0, None, T0)
    assert states([out]) == ['idle'] and sup.last_stamp == T0 and sup.settling
    q1 = Q0 + np.array([0.001, 0.0, 0.0, 0.0])
    sup.joint_state(T0 + 0.01, q1, None, T0 + 0.01)
    assert sup.qd == pytest.approx([0.1, 0.0, 0.0, 0.0])


def test_non_finite_and_stale_joint_states_are_not_used(arm):
    sup = arm.sup
    before = sup.last_stamp
    out = sup.joint_state(arm.t + 0.01, [math.nan, 0.0, 0.0, 0.0], ZERO, arm.t + 0.01)
    assert out.command is None and out.notes[0].throttle and 'not finite' in out.notes[0].text
    assert sup.last_stamp == before
    # Arrived later than watchdog_timeout after its stamp: too old to command with.
    out = arm.tick(latency=0.15)[0]
    assert out.command is None and sup.last_stamp == before


# --- plans ---------------------------------------------------------------------------------------
def test_a_plan_executes_and_ends_done_holding_its_last_point(arm, kin):
    sup = arm.sup
    verdict, out = start_plan(arm, kin, stamp='stamp-7', lead=0.05)
    status = out.statuses[0]
    assert 'from the held pose' in status.message and status.plan_stamp == 'stamp-7'
    assert 'trajectory' in notes([out]) and sup.plan_start == pytest.approx(arm.t + 0.05)
    outs = arm.tick(50, follow=True)
    assert all(o.command is not None for o in outs)
    assert 0.3 < sup.status.progress < 0.6
    outs = arm.tick(60, follow=True)
    assert states(outs) == ['done']
    done = [s for o in outs for s in o.statuses][0]
    assert 'trajectory done' in done.message and done.progress == 1.0
    assert done.plan_stamp == 'stamp-7'
    assert sup.plan is None and sup.hold_q == pytest.approx(verdict.plan.final_q)
    # Control's own figures of the plan, for control/status, as its message says them (the arm
    # follows one joint state late here).
    assert 0.0 < done.tracking_rms <= done.tracking_max < 0.01
    assert f'RMS {done.tracking_rms * 100:.1f} cm, max {done.tracking_max * 100:.1f} cm' in \
        done.message
    # Done holds the plan's last point.
    out = arm.tick()[0]
    assert out.command is not None and sup.state == 'done'
    assert kin.fk(sup.hold_q)[2] == pytest.approx(kin.fk(Q0)[2] + 0.2, abs=1e-5)
    assert start_plan(arm, kin)[1].statuses[0].tracking_rms == 0.0  # reset for the next plan


def test_a_plan_starting_in_the_past_or_unstamped_starts_now(arm, kin):
    sup = arm.sup
    out = sup.offer_plan('s', arm.t - 0.5, make_plan(kin, arm.q), arm.t)
    assert sup.plan_start == arm.t and 'in the past' in notes([out])
    out = sup.offer_plan('s', 0.0, make_plan(kin, arm.q), arm.t + 0.001)
    assert sup.plan_start == arm.t + 0.001 and 'in the past' not in notes([out])


def test_a_plan_replaces_the_plan_in_progress(arm, kin):
    sup = arm.sup
    first, _ = start_plan(arm, kin, stamp='first')
    arm.tick(30, follow=True)
    second = make_plan(kin, arm.q, dz=-0.1)
    out = sup.offer_plan('second', arm.t, second, arm.t)
    assert states([out]) == ['executing'] and 'replacing the one in progress' in \
        out.statuses[0].message and out.statuses[0].progress == 0.0
    assert sup.plan is second.plan and sup.status.plan_stamp == 'second'
    outs = arm.tick(110, follow=True)
    assert states(outs) == ['done'] and sup.hold_q == pytest.approx(second.plan.final_q)


def test_a_refused_plan_while_holding_or_done_is_rejected(arm, kin):
    sup = arm.sup
    out = sup.offer_plan('bad', arm.t, Validation(False, 'point 3: out of reach', 3), arm.t)
    assert states([out]) == ['rejected'] and sup.state == 'rejected'
    assert out.statuses[0].message == ('trajectory rejected, nothing of it executes: point 3: '
                                       'out of reach')
    assert out.statuses[0].plan_stamp == 'bad' and out.notes[0].level == 'warning'
    out = arm.tick()[0]
    assert out.command is not None and sup.state == 'rejected'  # still holding
    out = sup.reject('bad-2', 'the plan is in frame "map"')
    assert states([out]) == ['rejected'] and sup.status.plan_stamp == 'bad-2'
    # rejected -> executing -> done -> rejected.
    start_plan(arm, kin)
    arm.tick(110, follow=True)
    assert sup.state == 'done'
    out = sup.reject('bad-3', 'no')
    assert states([out]) == ['rejected'] and sup.state == 'rejected'


def test_a_refused_plan_leaves_a_plan_in_progress_alone(arm, kin):
    sup = arm.sup
    verdict, _ = start_plan(arm, kin, stamp='running')
    arm.tick(20, follow=True)
    out = sup.offer_plan('bad', arm.t, Validation(False, 'too fast'), arm.t)
    # Said once on the wire, then control goes on saying what it does.
    assert states([out]) == ['rejected'] and out.statuses[0].plan_stamp == 'bad'
    assert sup.state == 'executing' and sup.status.plan_stamp == 'running'
    assert sup.plan is verdict.plan
    assert 'executing a 1.00 s trajectory' in sup.status.message
    assert states(arm.tick(100, follow=True)) == ['done']


# --- teleoperation -------------------------------------------------------------------------------
def test_zero_commands_never_take_over(arm):
    sup = arm.sup
    for _ in range(10):
        assert not arm.teleop(ZERO).statuses
        arm.tick()
    assert sup.state == 'holding' and not sup.teleop.active


@pytest.mark.parametrize('before', ['holding', 'done', 'rejected'])
def test_teleop_takes_over_from_holding_done_and_rejected(arm, kin, before):
    sup = arm.sup
    if before == 'done':
        start_plan(arm, kin)
        arm.tick(110, follow=True)
    elif before == 'rejected':
        sup.reject('x', 'no')
    assert sup.state == before
    hold = sup.hold_q.copy()
    hold_command = arm.tick()[0].command
    out = arm.teleop(SWING)
    assert states([out]) == ['teleop'] and 'driving in joint mode' in out.statuses[0].message
    assert sup.teleop.q == pytest.approx(hold) and sup.teleop.qd == pytest.approx(ZERO)
    # Bumpless: the reference goes on from the held pose at rest, by one step of the
    # acceleration limit (0.3 rad/s^2 for the swing); the command changes by what that step
    # asks for (its feed-forward and feedback), nothing else.
    first = arm.tick()[0].command
    r_q, r_qd = sup.teleop.q, sup.teleop.qd
    assert np.abs(r_q - hold).max() <= 0.5 * 0.3 * PERIOD**2 + 1e-12
    assert np.abs(r_qd).max() <= 0.3 * PERIOD + 1e-12
    ff = sup.control.feed_forward
    step = ff.torque(r_q, r_qd, r_qd / PERIOD) - ff.torque(hold, ZERO, ZERO) \
        + GAINS.kp * (r_q - hold) + GAINS.kd * r_qd
    assert first - hold_command == pytest.approx(step, abs=50.0)
    arm.drive(50)
    assert sup.teleop.qd[0] > 0.1 and arm.q[0] > 0.01


def test_teleop_takes_over_a_plan_bumplessly(arm, kin):
    sup = arm.sup
    verdict, _ = start_plan(arm, kin)
    arm.tick(40, follow=True)
    ref = verdict.plan.sample(arm.t - sup.plan_start)
    assert np.any(np.abs(ref.qd) > 0.05), 'the plan should be moving here'
    out = arm.teleop(np.array([0.0, 0.0, 0.05, 0.0]), mode='task')
    assert states([out]) == ['teleop']
    assert 'aborting the trajectory at 40 %' in out.statuses[0].message
    assert 'trajectory aborted at 40 %' in notes([out]) and sup.plan is None
    assert sup.status.progress == 0.0
    # The teleop reference starts at the plan's reference of that instant, velocity included.
    assert sup.teleop.q == pytest.approx(ref.q) and sup.teleop.qd == pytest.approx(ref.qd)
    # The next references continue the motion: the first step moves as far as the plan would.
    nxt = verdict.plan.sample(arm.t + PERIOD - sup.plan_start)
    arm.tick(follow=True)
    assert sup.teleop.q == pytest.approx(nxt.q, abs=1e-4)


def test_plans_are_refused_while_the_operator_drives(arm, kin):
    sup = arm.sup
    arm.drive(20)
    assert sup.state == 'teleop'
    assert sup.plan_refusal(arm.t) == TELEOP_REFUSAL
    out = sup.offer_plan('p', arm.t, make_plan(kin, arm.q), arm.t)
    assert states([out]) == ['rejected'] and 'an operator is driving' in out.statuses[0].message
    assert sup.state == 'teleop' and sup.teleop.active
    # Zero commands: the reference comes to rest, but a zero command keeps the session alive
    # and the deadman has not run out; once no non-zero command came for the deadman timeout
    # and the arm is at rest, a plan is accepted and takes over.
    for _ in range(40):
        arm.teleop(ZERO)
        arm.tick(follow=True)
    assert sup.teleop.active and not np.any(sup.teleop.qd)
    assert sup.plan_refusal(arm.t) is None
    out = sup.offer_plan('p2', arm.t, make_plan(kin, arm.q), arm.t)
    assert states([out]) == ['executing'] and not sup.teleop.active


def test_the_deadman_brings_the_arm_to_rest_and_holds(arm):
    sup = arm.sup
    arm.drive(30)
    speed = sup.teleop.qd[0]
    assert speed > 0.05
    outs = arm.tick(5, follow=True)  # no command for 0.05 s: the last one still drives
    assert not states(outs) and sup.teleop.qd[0] > speed
    outs = arm.tick(30, follow=True)
    assert 'teleop' in states(outs)
    assert any('coming to rest' in s.message for o in outs for s in o.statuses)
    outs += arm.tick(100, follow=True)
    assert states(outs)[-1] == 'holding' and not sup.teleop.active
    held = [s for o in outs for s in o.statuses][-1].message
    assert held.startswith('teleop ended: no command for 0.3 s') and 'stuck' not in held
    # It holds where the reference came to rest, within 0.3 rad/s^2 of braking.
    assert sup.hold_q[0] > Q0[0] + speed * 0.3
    assert arm.tick()[0].command is not None and sup.state == 'holding'


def test_a_stuck_arm_is_held_where_it_is(arm):
    sup = arm.sup
    stuck = arm.q.copy()
    outs = []
    for _ in range(150):  # the reference runs ahead of an arm that does not move
        outs.append(arm.teleop(SWING))
        outs += arm.tick()
    assert sup.teleop.q[0] - stuck[0] == pytest.approx(0.1)  # max_lead
    assert any('lags its reference by over 0.1 rad' in s.message
               for o in outs for s in o.statuses)
    outs = arm.tick(150)
    assert states(outs)[-1] == 'holding'
    assert 'the measured one' in sup.status.message and sup.hold_q == pytest.approx(stuck)


def test_stale_and_bad_teleop_commands_are_ignored_said_once(arm):
    sup = arm.sup
    out = arm.teleop(SWING, stamp=arm.t - 0.5)
    assert not out.statuses and 'stamped' in notes([out]) and 'use_sim_time' in notes([out])
    assert not arm.teleop(SWING, stamp=arm.t - 0.5).notes  # said once
    assert sup.state == 'holding' and not sup.teleop.active
    out = arm.teleop(SWING, mode='cartesian')
    assert not out.statuses and "mode must be 'joint' or 'task'" in notes([out])
    out = arm.teleop([0.1, 0.2])
    assert not out.statuses and not out.notes  # the same reason ('bad'): not said again
    # A good command is taken, and the next stale one is said again.
    assert states([arm.teleop(SWING)]) == ['teleop']
    assert 'stamped' in notes([arm.teleop(SWING, stamp=arm.t + 1.0)])


# --- faults --------------------------------------------------------------------------------------
def test_watchdog_trips_and_recovers(arm, kin):
    sup = arm.sup
    start_plan(arm, kin)
    arm.tick(30, follow=True)
    assert not sup.check_watchdog(arm.t + 0.099).statuses  # within the timeout
    out = sup.check_watchdog(arm.t + 0.12)
    assert states([out]) == ['watchdog'] and out.notes[-1].level == 'error'
    assert 'the trajectory was aborted at 30 %' in out.statuses[0].message
    assert sup.plan is None and sup.plan_refusal(arm.t + 0.12) == WATCHDOG_REFUSAL
    assert not sup.check_watchdog(arm.t + 0.5).statuses  # said once
    # Joint states that arrive late are not used; nothing is commanded (the brakes hold).
    assert arm.tick(latency=0.2)[0].command is None
    assert 'no fresh joint states' in notes([arm.teleop(SWING, now=arm.t + 0.2)])
    arm.q = arm.q + np.array([0.0, 0.002, 0.0, 0.0])  # where the brakes stopped it
    out = arm.tick()[0]
    # Held once at rest there (settle_window), commanding nothing until then.
    assert states([out]) == ['idle'] and 'joint states are back' in out.statuses[0].message
    assert out.command is None and sup.plan_refusal(arm.t) == SETTLE_REFUSAL
    out = arm.settle()[-1]
    assert states([out]) == ['holding'] and 'joint states are back' in out.statuses[0].message
    assert sup.hold_q == pytest.approx(arm.q) and out.command is not None
    # From teleop too: the session ends.
    arm.drive(5)
    assert sup.state == 'teleop'
    out = sup.check_watchdog(arm.t + 0.2)
    assert states([out]) == ['watchdog'] and 'teleop ended' in out.statuses[0].message
    assert not sup.teleop.active


def test_a_gap_in_the_joint_states_is_a_watchdog_trip_even_unchecked(arm, kin):
    """A link that comes back: the first fresh joint state after a gap of 2.1 s comes before the
    periodic check has run. The brakes have had the arm since; the plan must not go on from
    where it would be by now (seen over a cut link: the swing reference 0.83 rad ahead of the
    arm and the swing torque at its limit)."""
    sup = arm.sup
    start_plan(arm, kin)
    arm.tick(30, follow=True)
    held = arm.q.copy()
    arm.t = round(arm.t + 2.1, 9)      # no joint state, and no watchdog check, for 2.1 s
    out = sup.joint_state(arm.t, held, np.zeros(4), arm.t)
    assert states([out]) == ['watchdog', 'idle'], states([out])
    assert 'the trajectory was aborted at 30 %' in out.statuses[0].message
    assert sup.plan is None and out.command is None
    # Once at rest, what it commands holds the measured pose: no lead of the old plan's
    # reference.
    outs = arm.settle()
    assert states(outs) == ['holding'] and len(outs) == 20
    assert sup.hold_q == pytest.approx(held)
    assert all(states([o]) == [] and o.command is not None for o in arm.tick(20))


def test_emergency_stop_brings_to_rest_then_stops_commanding(arm, kin):
    sup = arm.sup
    start_plan(arm, kin)
    arm.tick(40, follow=True)
    out = sup.emergency_stop(True, arm.t + 0.005)
    assert states([out]) == ['estop'] and out.answer.startswith('emergency stop engaged at t')
    assert 'the trajectory was aborted at 40 %' in out.answer and sup.plan is None
    assert sup.estop_time == arm.t
    assert sup.emergency_stop(True, arm.t).answer == 'the emergency stop was already engaged'
    # The arm still moves: damped to rest at the measured pose (zero velocity reference) ...
    arm.qd = np.array([0.0, 0.0, 0.2, 0.0])
    outs = arm.tick(20)
    assert all(o.command is not None for o in outs) and sup.estop_commanding
    assert outs[-1].command[2] < sup.control.feed_forward.gravity(arm.q)[2]  # braking torque
    # ... for at most estop_stop_time, then nothing (the brakes hold).
    outs = arm.tick(40)
    sent = [o.command is not None for o in outs]
    last = sent.index(False)  # 0.5 s after the stop (the 50th or 51st joint state)
    assert last in (30, 31) and not any(sent[last:])
    assert 'still moving after 0.5' in notes(outs)
    # Plans are refused; teleop is ignored (said once).
    assert sup.plan_refusal(arm.t) == ESTOP_REFUSAL
    out = sup.offer_plan('p', arm.t, make_plan(kin, arm.q), arm.t)
    assert states([out]) == ['rejected'] and sup.state == 'estop'
    out = arm.teleop(SWING)
    assert not out.statuses and 'emergency stop is engaged' in notes([out])
    assert not arm.teleop(SWING).notes
    # Release: holding the pose the arm is in.
    arm.qd = ZERO
    arm.q = arm.q + np.array([0.0, 0.0, 0.01, 0.0])  # where the brakes stopped it
    assert arm.tick()[0].command is None
    out = sup.emergency_stop(False, arm.t)
    assert states([out]) == ['holding'] and 'released' in out.answer
    assert sup.hold_q == pytest.approx(arm.q)
    assert arm.tick()[0].command is not None
    assert sup.emergency_stop(False, arm.t).answer == \
        'the emergency stop was not engaged; nothing to release'


def test_emergency_stop_at_rest_stops_commanding_at_once(arm):
    sup = arm.sup
    sup.emergency_stop(True, arm.t)
    outs = arm.tick(3)
    # The step that finds the arm at rest still sends its (gravity-holding) command.
    assert [o.command is not None for o in outs] == [True, False, False]
    assert 'arm at rest after 0.01 s' in notes(outs)
    assert outs[0].command == pytest.approx(sup.control.feed_forward.gravity(arm.q), rel=1e-6)


def test_emergency_stop_ends_teleop_and_ignores_commands(arm):
    sup = arm.sup
    arm.drive(10)
    out = sup.emergency_stop(True, arm.t)
    assert states([out]) == ['estop'] and '; teleop ended' in out.answer
    assert not sup.teleop.active
    out = arm.teleop(SWING)
    assert not out.statuses and sup.state == 'estop'
    sup.emergency_stop(False, arm.t)
    assert sup.state == 'holding'
    # After the release, the next non-zero command drives again.
    assert states([arm.teleop(SWING)]) == ['teleop']


def test_emergency_stop_before_any_joint_state(sup):
    out = sup.emergency_stop(True, T0)
    assert states([out]) == ['estop'] and not sup.estop_commanding and sup.estop_time == T0
    out = sup.emergency_stop(False, T0 + 1.0)
    assert states([out]) == ['idle'] and 'no fresh joint states' in out.answer


def test_emergency_stop_during_a_watchdog(arm):
    sup = arm.sup
    sup.check_watchdog(arm.t + 0.2)
    assert sup.state == 'watchdog'
    out = sup.emergency_stop(True, arm.t + 0.2)
    assert states([out]) == ['estop'] and not sup.estop_commanding
    out = sup.emergency_stop(False, arm.t + 0.3)
    assert states([out]) == ['watchdog'] and 'nothing is commanded' in out.answer
    # Joint states come back while the stop is engaged: no 'holding' status, no command.
    sup.emergency_stop(True, arm.t + 0.3)
    arm.t += 0.3
    outs = arm.tick(2)
    assert not states(outs) and all(o.command is None for o in outs)
    assert not sup.watchdog_tripped and sup.state == 'estop'


@pytest.mark.parametrize('during', ['executing', 'teleop', 'estop', 'stopped'])
def test_sim_time_jumping_back_drops_the_plan_and_holds(arm, kin, during):
    sup = arm.sup
    if during == 'executing':
        start_plan(arm, kin)
        arm.tick(30, follow=True)
    elif during == 'teleop':
        arm.drive(10)
    elif during == 'stopped':
        sup.stop(arm.t)
        arm.tick(3)
    else:
        sup.emergency_stop(True, arm.t)
    sup.control.pid.i_term[:] = 1.0
    assert sup.state == during
    arm.t = 1.0  # the simulator was reset, the arm at rest
    arm.qd = ZERO
    out = arm.tick(follow=True)[0]
    assert 'sim time jumped back from' in notes([out])
    assert sup.plan is None and not sup.teleop.active and sup.last_stamp == arm.t
    if during == 'estop':
        assert not out.statuses and sup.state == 'estop'
        return
    assert states([out]) == ['holding'] and 'jumped back' in out.statuses[0].message
    if during == 'executing':
        assert 'the trajectory was aborted at 30 %' in out.statuses[0].message
    elif during == 'teleop':
        assert '; teleop ended' in out.statuses[0].message
    else:
        assert not sup.stopped  # a reset is a new world: it is held
    assert sup.hold_q == pytest.approx(arm.q)
    assert out.command == pytest.approx(sup.control.feed_forward.gravity(arm.q), rel=1e-6)


def test_a_long_gap_between_joint_states_does_not_integrate(kin):
    # With a watchdog longer than MAX_DT (with the default, 0.1 s, the gap is a watchdog trip).
    sup = Supervisor(kin, GAINS, 0.0, TeleopConfig(),
                     SupervisorConfig(**{**CONFIG, 'watchdog_timeout': 0.5}))
    arm = Arm(sup)
    arm.settle()
    arm.q = Q0 + np.array([0.0, 0.01, 0.0, 0.0])
    arm.tick()
    i_before = sup.control.pid.i_term.copy()
    arm.t += MAX_DT  # the next state comes MAX_DT + PERIOD later, still fresh on arrival
    arm.tick()
    assert sup.control.pid.i_term == pytest.approx(i_before)
    arm.tick()
    assert sup.control.pid.i_term[1] != pytest.approx(i_before[1])


# --- control/stop --------------------------------------------------------------------------------
def test_stop_brings_to_rest_then_stops_commanding_until_a_plan(arm, kin):
    sup = arm.sup
    start_plan(arm, kin)
    arm.tick(40, follow=True)
    out = sup.stop(arm.t + 0.005)
    assert states([out]) == ['stopped'] and out.answer.startswith('stopped at t')
    assert 'the trajectory was aborted at 40 %' in out.answer and sup.plan is None
    assert out.statuses[0].message == out.answer and sup.stop_time == arm.t
    assert sup.stop(arm.t).answer.startswith('already stopped')
    # Damped to rest at the measured pose, as the e-stop does, for at most estop_stop_time ...
    arm.qd = np.array([0.0, 0.0, 0.2, 0.0])
    outs = arm.tick(60)
    sent = [o.command is not None for o in outs]
    last = sent.index(False)
    assert last in (50, 51) and not any(sent[last:]) and 'stop: arm still moving' in notes(outs)
    assert outs[20].command[2] < sup.control.feed_forward.gravity(arm.q)[2]  # braking torque
    # ... then nothing (the brakes hold), with no new status, also on the watchdog's checks.
    arm.qd = ZERO
    outs = arm.tick(100)
    assert all(o.command is None for o in outs) and not states(outs)
    assert sup.state == 'stopped' and sup.plan_refusal(arm.t) is None  # it does not latch
    # A refused plan: said once, then still stopped, nothing commanded.
    out = sup.offer_plan('bad', arm.t, Validation(False, 'too fast'), arm.t)
    assert states([out]) == ['rejected'] and sup.state == 'stopped'
    assert arm.tick()[0].command is None
    # The next accepted plan moves the arm again: stopped -> executing -> done.
    verdict = make_plan(kin, arm.q)
    out = sup.offer_plan('next', arm.t, verdict, arm.t)
    assert states([out]) == ['executing'] and 'from the stopped arm' in out.statuses[0].message
    assert not sup.stopped
    outs = arm.tick(110, follow=True)
    assert all(o.command is not None for o in outs) and states(outs) == ['done']


def test_stop_at_rest_stops_commanding_at_once(arm):
    sup = arm.sup
    out = sup.stop(arm.t)
    assert states([out]) == ['stopped'] and '; the trajectory' not in out.answer
    outs = arm.tick(3)
    assert [o.command is not None for o in outs] == [True, False, False]
    assert 'stop: arm at rest after 0.01 s' in notes(outs)


def test_stop_from_holding_and_teleop_then_teleop_takes_over(arm):
    sup = arm.sup
    arm.drive(10)
    out = sup.stop(arm.t)
    assert states([out]) == ['stopped'] and '; teleop ended' in out.answer
    assert not sup.teleop.active
    arm.qd = ZERO
    arm.tick(3)
    arm.q = arm.q + np.array([0.0, 0.005, 0.0, 0.0])  # where the brakes stopped it
    assert arm.tick()[0].command is None
    # An operator takes the stopped arm from where it is measured, at rest.
    out = arm.teleop(SWING)
    assert states([out]) == ['teleop'] and not sup.stopped
    assert sup.teleop.q == pytest.approx(arm.q) and sup.teleop.qd == pytest.approx(ZERO)
    assert arm.tick(follow=True)[0].command is not None


def test_a_stop_survives_a_watchdog(arm, kin):
    sup = arm.sup
    start_plan(arm, kin)
    arm.tick(20, follow=True)
    sup.stop(arm.t)
    out = sup.check_watchdog(arm.t + 0.2)
    assert states([out]) == ['watchdog']
    arm.t += 0.2
    out = arm.tick()[0]
    assert states([out]) == ['stopped'] and 'still stopped' in out.statuses[0].message
    assert out.command is None and all(o.command is None for o in arm.tick(5))
    # Stopped while the watchdog is tripped: the fault stays on the wire; stopped after it.
    sup.check_watchdog(arm.t + 0.2)
    sup.stopped = False
    out = sup.stop(arm.t + 0.2)
    assert not out.statuses and 'no fresh joint states' in out.answer and sup.stopped
    arm.t += 0.2
    assert states(arm.tick()) == ['stopped']


def test_stop_during_and_before_an_emergency_stop(sup):
    assert 'nothing to stop' in sup.stop(T0).answer and sup.state == 'idle' and not sup.stopped
    arm = Arm(sup)
    arm.tick()
    sup.stop(arm.t)
    arm.tick(3)
    out = sup.emergency_stop(True, arm.t)
    assert states([out]) == ['estop']
    assert 'emergency stop is engaged' in sup.stop(arm.t).answer and sup.state == 'estop'
    # The release holds the pose, as it says: the stop is over.
    out = sup.emergency_stop(False, arm.t)
    assert states([out]) == ['holding'] and not sup.stopped
    assert arm.tick()[0].command is not None


# --- the protective field ------------------------------------------------------------------------
def test_a_protective_stop_brings_to_rest_until_clear_then_a_plan_moves_again(arm, kin):
    """executing -> protective -> stopped -> executing."""
    sup = arm.sup
    start_plan(arm, kin)
    arm.tick(30, follow=True)
    out = sup.protective_stop('protective stop: obstacle 3 would come within 0.10 m', arm.t)
    assert states([out]) == ['protective'] and sup.plan is None and sup.stopped
    assert 'obstacle 3' in out.statuses[0].message and 'aborted at 30 %' in out.answer
    # A second trip while stopped says nothing new.
    assert not sup.protective_stop('again', arm.t).statuses
    # Brought to rest as the stop does, then nothing commanded (the brakes hold).
    arm.qd = ZERO
    outs = arm.tick(5)
    assert outs[0].command is not None and all(o.command is None for o in outs[1:])
    assert sup.state == 'protective'
    # The field clear: 'stopped', still nothing commanded until a plan.
    out = sup.field_clear(1.0, arm.t)
    assert states([out]) == ['stopped'] and 'protective stop cleared' in out.answer
    assert arm.tick()[0].command is None and not sup.protective
    verdict = make_plan(kin, arm.q)
    out = sup.offer_plan('resumed', arm.t, verdict, arm.t)
    assert states([out]) == ['executing']
    assert states(arm.tick(110, follow=True)) == ['done']


def test_a_protective_stop_needs_a_running_plan_and_yields_to_the_estop(arm, kin):
    sup = arm.sup
    assert not sup.protective_stop('nothing runs', arm.t).statuses   # holding: no motion
    assert sup.state == 'holding'
    start_plan(arm, kin)
    arm.tick(10, follow=True)
    sup.emergency_stop(True, arm.t)
    assert not sup.protective_stop('during the e-stop', arm.t).statuses
    assert sup.state == 'estop'
    assert not sup.field_clear(1.0, arm.t).statuses
