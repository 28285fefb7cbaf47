"""Tests of the load sequence: every phase and transition, in sim time (no ROS).

A fake world answers the sequence's requests as the graph would: perception's goal, control's
payload_kg, plan_load (a plan stamped with the sim time of the call), control/status, the stop.

Transitions covered (from -> to: the test):
    perceive -> load -> dump -> return -> pass_done -> perceive ... -> succeeded:
        test_passes_run_every_phase_in_order
    perceive -> failed (no fresh goal): test_a_stale_or_early_goal_is_not_used
    perceive (control not ready) -> load, or -> failed:
        test_a_pass_waits_for_a_control_that_is_not_ready_yet
    load -> failed (payload refused, plan refused, control refused): test_failures_end_the_goal
    load, return -> stopping -> failed (motion timeout): test_a_motion_that_never_ends_is_stopped
    perceive, load, dump, return -> stopping -> canceled: test_cancel_in_every_phase_stops_the_arm
    stopping (a plan still out) -> stopping -> canceled: test_cancel_while_planning_stops_its_plan
    stopping -> canceled (the stop failed or was not answered): test_a_failed_stop_says_so
    load, return -> protected -> load, return (planned again from the stopped arm) -> succeeded:
        test_a_protective_stop_waits_for_the_field_then_plans_again
    protected (plan refused) -> protected -> ... -> failed (protective_timeout):
        test_a_blocked_way_after_a_protective_stop_is_asked_again_then_fails
"""
from dataclasses import replace
import math

from excavator_task import sequence as seq
import numpy as np
import pytest

GOAL = [1.0, 5.0, 3.5, 0.6]
HOME = [5.5, 0.0, 1.0, 3.0]
CFG = seq.TaskConfig(dump_dwell=1.0, goal_settle=0.5, goal_fresh=1.0, goal_timeout=20.0,
                     motion_timeout=40.0, service_timeout=10.0)


class World:
    """The graph, as seen by the sequence: answers its requests, advances sim time."""

    def __init__(self, run: seq.LoadSequence, t: float = 10.0):
        self.run = run
        self.t = t
        self.requests = []   # every request, in order
        self.phases = []     # every phase the feedback went through, in order
        self.texts = []      # every feedback text, in order
        self.plans = []      # the Plan requests
        self.stamp = None    # of the newest plan that control runs
        self.heartbeat = None  # control/status, sent again every 0.1 s as control's heartbeat
        # The whole truck's check of the way back from a dump spot (Plan 'check', not
        # executed) is answered at once: refused with the first of these messages (taken),
        # clear once none is left.
        self.check_refusals = []
        self.checks = []     # the 'check' Plan requests, in order
        self.beat_at = t

    def take(self, requests):
        self.requests += requests
        for fb in self.run.emitted:
            self.texts.append(fb.text)
            if not self.phases or self.phases[-1] != fb.phase_name:
                self.phases.append(fb.phase_name)
        self.run.emitted.clear()
        checks = [r for r in requests if isinstance(r, seq.Plan) and r.label == 'check']
        if checks and not self.run.finished:
            c = checks[-1]
            self.checks.append(c)
            assert not c.execute and c.use_start and c.bucket_empty
            why = self.check_refusals.pop(0) if self.check_refusals else None
            ok = why is None
            self.take(self.run.planned(ok, 'planned' if ok else why,
                                       c.primitive, c.goal, None, c.start, 4.0, self.t))
        return requests

    def last(self, kind):
        found = [r for r in self.requests if isinstance(r, kind)]
        return found[-1] if found else None

    def advance(self, dt: float, step: float = 0.05):
        end = self.t + dt
        while self.t < end - 1e-9 and not self.run.finished:
            self.t = round(self.t + step, 9)
            if self.heartbeat is not None and self.t - self.beat_at >= 0.1 - 1e-9:
                self.beat_at = self.t
                self.take(self.run.control(*self.heartbeat[:-1], self.t))
            if not self.run.finished:
                self.take(self.run.tick(self.t))

    def goal(self, age: float = 0.1, side: str = 'left'):
        return self.take(self.run.load_goal(self.t - age, side, GOAL, self.t))

    def payload(self, ok: bool = True):
        return self.take(self.run.payload_set(ok, '' if ok else 'out of range', self.t))

    def planned(self, ok: bool = True, primitive: str = 'load_left', duration: float = 6.0,
                bound: float = 5.5):
        self.stamp = self.t
        plan = self.last(seq.Plan)
        self.plans.append(plan)
        goal = GOAL if plan.label == 'load' else plan.goal
        return self.take(self.run.planned(ok, 'planned' if ok else 'no such goal',
                                          primitive if plan.label == 'load' else plan.primitive,
                                          goal, self.stamp, HOME, duration, self.t, bound))

    def status(self, state: str, progress: float = 0.0, stamp='plan', err=0.01, rms=0.02,
               mx=0.04):
        stamp = self.stamp if stamp == 'plan' else stamp
        self.heartbeat = (state, stamp, f'control {state}', [err, 0.0, 0.0, 0.1], progress, rms,
                          mx, self.t)
        self.beat_at = self.t
        return self.take(self.run.control(*self.heartbeat))

    def motion(self, duration: float = 6.0):
        """control executes the newest plan for duration [s], then says done."""
        self.status('executing')
        self.advance(duration / 2)
        self.status('executing', 0.5)
        assert self.run.feedback.progress == 0.5
        self.advance(duration / 2)
        return self.status('done', 1.0)

    def one_pass(self, duration: float = 6.0):
        self.advance(0.7)      # the goal must be stamped goal_settle after the pass began
        self.goal()
        self.payload()
        self.planned(duration=duration)
        self.motion(duration)
        self.advance(CFG.dump_dwell)
        self.payload()
        self.planned(duration=duration)
        return self.motion(duration)


def start(passes: int = 1, primitive: str = '', t: float = 10.0) -> World:
    world = World(seq.LoadSequence(passes, primitive, CFG), t)
    world.take(world.run.start(world.t))
    return world


# --- goals -------------------------------------------------------------------------------------
def test_passes_win_over_the_target_mass():
    assert seq.passes_for(2, 9999.0, CFG) == (2, None)
    assert seq.passes_for(0, 3200.0, CFG) == (2, None)
    assert seq.passes_for(0, 3201.0, CFG) == (3, None)
    assert seq.passes_for(0, 100.0, CFG) == (1, None)
    n, why = seq.passes_for(0, 0.0, CFG)
    assert n == 0 and 'give passes > 0, or target_mass_kg > 0' in why
    assert 'target_mass_kg nan' in seq.passes_for(0, math.nan, CFG)[1]
    assert 'at most max_passes 20' in seq.passes_for(21, 0.0, CFG)[1]
    assert 'needs 32 passes' in seq.passes_for(0, 50000.0, CFG)[1]


def test_primitives_are_checked_against_the_library():
    names = ['load_left', 'return_left', 'load_right']
    assert seq.primitive_problem('', names) is None
    assert seq.primitive_problem('load_left', names) is None
    assert 'unknown primitive' in seq.primitive_problem('load_up', names)
    assert 'no return_right' in seq.primitive_problem('load_right', names)
    assert seq.return_side('load_left', 'right') == 'left'
    assert seq.return_side('my_dump', 'right') == 'right'


# --- a whole goal ------------------------------------------------------------------------------
def test_passes_run_every_phase_in_order():
    w = start(passes=2)
    fb = w.run.feedback
    assert w.phases == ['perceive'] and fb.pass_number == 1 and fb.passes_goal == 2
    assert not w.requests  # nothing moves before a fresh goal
    # perceive -> load: payload_kg of a full bucket, then plan_load (execute) of the load.
    w.advance(0.7)
    w.goal()
    assert w.phases[-1] == 'load' and w.requests == [seq.SetPayload(1600.0)]
    w.payload()
    plan = w.last(seq.Plan)
    # The goal and side this pass saw go to the planner: no race with its own subscription.
    assert plan == seq.Plan('load', primitive='load_left', use_goal=True, goal=list(GOAL))
    w.planned()
    assert fb.phase_name == 'load' and w.run.result.primitive == 'load_left'
    # Statuses about other plans change nothing but the feedback's error.
    w.status('done', stamp=-1.0, err=0.03)
    assert fb.phase_name == 'load' and fb.tracking_error == pytest.approx(0.03)
    t_load = w.t
    w.motion()
    # load -> dump: the dwell, in sim time; nothing asked meanwhile.
    assert fb.phase_name == 'dump' and len(w.requests) == 2
    assert w.run.result.final_error == pytest.approx(0.01)
    assert w.run.result.load_times[0] == pytest.approx(w.t - t_load + 0.0, abs=1e-6)
    w.advance(CFG.dump_dwell - 0.1)
    assert fb.phase_name == 'dump' and fb.bed_mass_kg == 0.0
    w.advance(0.1)
    # dump -> return: the estimate grows by a bucket; payload 0; the return to where the load
    # started, the bucket opened, faster, checked with an empty bucket.
    assert fb.phase_name == 'return' and fb.bed_mass_kg == 1600.0
    assert w.last(seq.SetPayload) == seq.SetPayload(0.0)
    w.payload()
    ret = w.last(seq.Plan)
    # The optimal timing (TOPP-RA) for both motions: no time scale.
    assert ret == seq.Plan('return', primitive='return_left', use_goal=True,
                           goal=HOME[:3] + [2.2], time_scale=0.0, bucket_empty=True,
                           timing='optimal')
    w.planned(bound=5.0)
    w.motion()
    # return -> pass_done -> perceive (pass 2).
    assert w.phases == ['perceive', 'load', 'dump', 'return', 'pass_done', 'perceive']
    assert fb.pass_number == 2 and w.run.result.passes == 1 and not w.run.finished
    cycle = w.run.result.cycle_times[0]
    assert cycle == pytest.approx(6.0 + 1.0 + 6.0, abs=0.2)
    # The bound: the load's and the return's least times (plan_load's) and the dump dwell.
    assert w.run.result.cycle_bounds == [pytest.approx(5.5 + 1.0 + 5.0)]
    w.one_pass()
    r = w.run.result
    assert w.run.finished and r.success and r.error_code == seq.ERROR_NONE
    assert r.passes == 2 and r.passes_goal == 2 and r.bed_mass_kg == 3200.0
    assert len(r.cycle_times) == 2 and len(r.load_times) == 2 and len(r.cycle_bounds) == 2
    assert r.tracking_rms == pytest.approx(0.02) and r.tracking_max == pytest.approx(0.04)
    assert r.goal == GOAL and r.primitive == 'load_left'
    assert '2 passes done, about 3200 kg in the bed' in r.message
    assert w.phases[-1] == 'pass_done'
    assert not w.take(w.run.tick(w.t + 100.0))  # finished: nothing more


def test_the_goal_s_primitive_and_the_truck_side_choose_the_return():
    w = start(primitive='load_right')
    w.advance(0.7)
    w.goal(side='left')
    w.payload()
    assert w.last(seq.Plan).primitive == 'load_right'
    w.planned(primitive='load_right')
    w.motion()
    w.advance(1.0)
    w.payload()
    assert w.last(seq.Plan).primitive == 'return_right'


def test_tracking_figures_are_weighted_by_duration():
    w = start()
    w.advance(0.7)
    w.goal()
    w.payload()
    w.planned(duration=6.0)
    w.status('done', rms=0.03, mx=0.05)
    w.advance(1.0)
    w.payload()
    w.planned(duration=2.0)
    w.status('done', rms=0.01, mx=0.02)
    r = w.run.result
    assert r.success and r.tracking_max == pytest.approx(0.05)
    assert r.tracking_rms == pytest.approx(math.sqrt((6 * 0.03**2 + 2 * 0.01**2) / 8))


def test_a_status_before_the_plan_s_answer_counts():
    """Control may say done about a short plan before plan_load's answer is in."""
    w = start()
    w.advance(0.7)
    w.goal()
    w.payload()
    w.stamp = w.t
    w.status('done')
    w.planned()
    assert w.run.feedback.phase_name == 'dump'


# --- perception ---------------------------------------------------------------------------------
def test_a_stale_or_early_goal_is_not_used():
    w = start()
    w.goal(age=0.0)          # stamped when the pass began: may show the truck before it moved
    w.advance(0.3)
    assert w.run.feedback.phase_name == 'perceive'
    w.goal(age=-5.0)         # from the future: from before a reset of the sim
    w.advance(0.3)
    w.goal(age=0.05)         # fresh now ...
    assert w.run.feedback.phase_name == 'load'
    w2 = start()
    w2.advance(1.0)
    w2.goal(age=0.2)
    w2.advance(2.0)
    assert w2.run.feedback.phase_name == 'load'  # a goal fresh on arrival is taken at once
    w3 = start()
    w3.advance(3.0)
    w3.take(w3.run.load_goal(w3.t - 1.5, 'left', GOAL, w3.t))  # too old
    w3.advance(CFG.goal_timeout)
    r = w3.run.result
    assert w3.run.finished and not r.success and r.error_code == seq.ERROR_PERCEPTION
    assert 'no fresh dump goal within 20 s' in r.message and not w3.requests


def test_a_pass_waits_for_a_control_that_is_not_ready_yet():
    """A control that has just started (idle: no joint state yet, or the arm coming to rest
    before it holds) would refuse the plan: the fresh goal waits for it, within goal_timeout."""
    w = start()
    w.status('idle', stamp=None)
    w.heartbeat = None
    w.advance(0.7)
    w.goal()
    assert w.run.feedback.phase_name == 'perceive' and not w.requests
    w.advance(0.3)
    w.goal()
    w.status('holding', stamp=None)        # ready: the next fresh goal is taken at once
    assert w.run.feedback.phase_name == 'load'
    assert isinstance(w.requests[-1], seq.SetPayload)
    w2 = start()
    w2.status('idle', stamp=None)
    w2.advance(0.7)
    w2.goal()
    w2.advance(CFG.goal_timeout)
    r = w2.run.result
    assert w2.run.finished and not r.success and r.error_code == seq.ERROR_CONTROL
    assert 'control was not ready for a plan within 20 s' in r.message, r.message
    assert 'control idle' in r.message and not w2.requests


# --- failures -----------------------------------------------------------------------------------
@pytest.mark.parametrize('where', ['payload', 'plan', 'rejected', 'estop', 'holding', 'return'])
def test_failures_end_the_goal(where):
    w = start()
    w.advance(0.7)
    w.goal()
    if where == 'payload':
        w.payload(ok=False)
        assert w.run.result.error_code == seq.ERROR_PLANNING
        assert 'control refused payload_kg: out of range' in w.run.result.message
        return
    w.payload()
    if where == 'plan':
        w.planned(ok=False)
        assert w.run.result.error_code == seq.ERROR_PLANNING
        assert 'plan_load (load): no such goal' in w.run.result.message
        return
    w.planned()
    if where == 'return':
        w.motion()
        w.advance(1.0)
        w.payload()
        w.planned(ok=False)
        assert w.run.result.error_code == seq.ERROR_PLANNING
        assert 'plan_load (return)' in w.run.result.message
        assert w.run.result.passes == 0 and w.run.result.bed_mass_kg == 1600.0
        return
    w.status('executing')
    w.status(where)
    r = w.run.result
    assert w.run.finished and r.error_code == seq.ERROR_CONTROL and not r.success
    assert f'control did not finish the load ({where}): control {where}' in r.message
    assert not any(isinstance(q, seq.Stop) for q in w.requests)


def _planned(label: str):
    """A world whose load (or, after it, its return) has just been planned."""
    w = start()
    w.advance(0.7)
    w.goal()
    w.payload()
    w.planned()
    if label == 'return':
        w.motion()
        w.advance(1.0)
        w.payload()
        w.planned()
    return w


@pytest.mark.parametrize('label', ['load', 'return'])
def test_a_motion_that_never_ends_is_stopped(label):
    w = _planned(label)
    w.status('executing')
    w.advance(CFG.motion_timeout + 0.1)
    assert w.run.feedback.phase_name == 'stopping' and w.last(seq.Stop) is not None
    assert not w.run.finished
    w.take(w.run.stopped(True, 'stopped at t = 1', w.t))
    r = w.run.result
    assert r.error_code == seq.ERROR_CONTROL and not r.success
    assert f'the {label} motion was not done within 40 s' in r.message


def test_an_unanswered_payload_change_fails():
    w = start()
    w.advance(0.7)
    w.goal()
    w.advance(CFG.service_timeout + 0.1)
    assert w.run.result.error_code == seq.ERROR_PLANNING
    assert 'did not answer the payload_kg change' in w.run.result.message


# --- cancel -------------------------------------------------------------------------------------
@pytest.mark.parametrize('phase', ['perceive', 'load', 'dump', 'return'])
def test_cancel_in_every_phase_stops_the_arm(phase):
    w = start()
    if phase != 'perceive':
        w.advance(0.7)
        w.goal()
        w.payload()
        w.planned()
        w.status('executing')
    if phase in ('dump', 'return'):
        w.status('done')
    if phase == 'return':
        w.advance(1.0)
        w.payload()
        w.planned()
    assert w.run.feedback.phase_name == phase
    n = len(w.requests)
    w.take(w.run.cancel(w.t))
    assert w.requests[n:] == [seq.Stop()] and w.phases[-1] == 'stopping'
    assert not w.take(w.run.cancel(w.t))  # asked once
    assert not w.run.finished
    w.status('stopped')  # control's status about the stopped plan is no failure here
    assert not w.run.finished
    w.take(w.run.stopped(True, 'stopped at t = 12.000 s: the arm is brought to rest', w.t))
    r = w.run.result
    assert w.run.finished and not r.success and r.error_code == seq.ERROR_CANCELED
    assert r.message.startswith(f'canceled in pass 1 ({phase}): stopped at t = 12.000 s')


def test_cancel_while_planning_stops_its_plan():
    w = start()
    w.advance(0.7)
    w.goal()
    w.payload()          # plan_load is out
    w.take(w.run.cancel(w.t))
    w.take(w.run.stopped(True, 'stopped', w.t))
    assert not w.run.finished  # the plan's answer is still out
    w.planned()          # it was executed: stop again
    assert [type(q) for q in w.requests].count(seq.Stop) == 2 and not w.run.finished
    w.take(w.run.stopped(True, 'stopped again', w.t))
    assert w.run.finished and w.run.result.error_code == seq.ERROR_CANCELED
    # A plan that failed needs no second stop.
    w = start()
    w.advance(0.7)
    w.goal()
    w.payload()
    w.take(w.run.cancel(w.t))
    w.take(w.run.stopped(True, 'stopped', w.t))
    w.planned(ok=False)
    assert w.run.finished and [type(q) for q in w.requests].count(seq.Stop) == 1


def test_a_failed_stop_says_so():
    w = start()
    w.take(w.run.cancel(w.t))
    w.take(w.run.stopped(False, 'the service control/stop is not available', w.t))
    r = w.run.result
    assert r.error_code == seq.ERROR_CANCELED and 'the stop failed' in r.message
    assert 'control/emergency_stop' in r.message
    w = start()
    w.take(w.run.cancel(w.t))
    w.advance(CFG.service_timeout + 0.1)
    assert w.run.finished and 'did not answer the stop' in w.run.result.message


def test_the_demonstration_timing_returns_at_return_time_scale():
    w = World(seq.LoadSequence(1, '', replace(CFG, timing='demonstration',
                                              return_time_scale=0.8)), 10.0)
    w.take(w.run.start(w.t))
    w.advance(0.7)
    w.goal()
    w.payload()
    assert w.last(seq.Plan).timing == 'demonstration'
    w.planned()
    w.motion()
    w.advance(CFG.dump_dwell)
    w.payload()
    ret = w.last(seq.Plan)
    assert ret.timing == 'demonstration' and ret.time_scale == 0.8 and ret.bucket_empty


# --- the protective field ----------------------------------------------------------------------
@pytest.mark.parametrize('phase', ['load', 'return'])
def test_a_protective_stop_waits_for_the_field_then_plans_again(phase):
    w = start()
    w.advance(0.7)
    w.goal()
    w.payload()
    if phase == 'return':
        w.planned()
        w.motion()
        w.advance(CFG.dump_dwell)
        w.payload()
    w.planned()
    first = w.last(seq.Plan)
    w.status('executing')
    w.advance(2.0)
    n = len(w.requests)
    w.status('protective')
    assert not w.run.finished and w.run.protective_stops == 1
    assert 'stopped by the protective field' in w.run.feedback.text
    # While the field is not clear: nothing is asked, however long (within the timeout).
    w.status('protective')
    w.advance(10.0)
    assert len(w.requests) == n and not w.run.finished
    # Clear: the same motion is planned again from where the arm stands, to the same goal.
    w.status('stopped')
    again = w.last(seq.Plan)
    assert len(w.requests) == n + 1 and again is not first
    assert again.label == first.label and list(again.goal) == list(first.goal)
    assert again.primitive == first.primitive and 'again' in w.run.feedback.text
    w.planned()
    if phase == 'load':
        w.motion()
        w.advance(CFG.dump_dwell)
        w.payload()
        # The return goes back to where the pass's load started, not to the stopped pose.
        w.planned()
        assert list(w.last(seq.Plan).goal)[:3] == HOME[:3]
    w.motion()
    assert w.run.finished and w.run.result.success, w.run.result.message


def test_a_blocked_way_after_a_protective_stop_is_asked_again_then_fails():
    w = start()
    w.advance(0.7)
    w.goal()
    w.payload()
    w.planned()
    w.status('executing')
    w.advance(1.0)
    w.status('protective')
    w.advance(2.0)
    w.status('stopped')
    n = len([r for r in w.requests if isinstance(r, seq.Plan)])
    w.planned(ok=False)            # the planner sees the obstacle still in the way
    assert not w.run.finished and 'asking again' in w.run.feedback.text
    w.advance(CFG.replan_interval + 0.1)
    assert len([r for r in w.requests if isinstance(r, seq.Plan)]) == n + 1
    # Refused every time: asked again every replan_interval until protective_timeout.
    asked = n + 1
    while not w.run.finished:
        w.planned(ok=False)
        w.advance(CFG.replan_interval + 0.1)
        now_asked = len([r for r in w.requests if isinstance(r, seq.Plan)])
        assert now_asked in (asked, asked + 1)
        asked = now_asked
    assert asked >= n + 0.8 * CFG.protective_timeout / (CFG.replan_interval + 0.1)
    assert not w.run.result.success
    assert w.run.result.error_code == seq.ERROR_CONTROL
    assert 'protective field' in w.run.result.message


# --- a truck that moves during the load --------------------------------------------------
def test_a_truck_that_moves_during_the_load_stops_it_then_it_loads_where_the_truck_is():
    w = start()
    w.advance(0.7)
    w.goal()
    w.payload()
    w.planned()
    w.status('executing')
    w.advance(1.0)
    # The truck drives off 1 m: perception's goal follows it.
    moved = [GOAL[0] + 1.0, GOAL[1], GOAL[2], GOAL[3]]
    w.take(w.run.load_goal(w.t - 0.05, 'left', [GOAL[0] + 0.1] + GOAL[1:], w.t))
    assert w.phases[-1] == 'load'                     # 0.1 m: within goal_moved
    w.take(w.run.load_goal(w.t - 0.05, 'left', moved, w.t))
    assert w.phases[-1] == 'stopping' and isinstance(w.requests[-1], seq.Stop)
    assert w.run.truck_moves == 1
    w.take(w.run.stopped(True, 'stopped at t', w.t))
    assert w.phases[-1] == 'load' and not w.run.finished
    assert 'waiting for a steady dump goal' in w.run.feedback.text
    n = len(w.requests)
    # Goals while the truck still moves are not used; two steady ones in a row are.
    w.advance(CFG.stop_settle + 0.6)   # the arm at rest, then goal_settle
    w.take(w.run.load_goal(w.t - 0.05, 'left', [moved[0] - 0.2] + moved[1:], w.t))
    w.advance(0.05)
    w.take(w.run.load_goal(w.t - 0.05, 'left', moved, w.t))
    assert len(w.requests) == n
    w.advance(0.05)
    w.take(w.run.load_goal(w.t - 0.05, 'left', [moved[0] + 0.01] + moved[1:], w.t))
    assert isinstance(w.requests[-1], seq.SetPayload)
    w.payload()
    plan = w.last(seq.Plan)
    assert plan.label == 'load' and plan.goal[0] == pytest.approx(moved[0] + 0.01)
    assert 'to where the truck is now' in w.run.feedback.text
    w.planned()
    w.motion()
    w.advance(CFG.dump_dwell)
    w.payload()
    w.planned()
    w.motion()
    assert w.run.finished and w.run.result.success, w.run.result.message


def test_a_planner_that_has_not_heard_joint_states_yet_is_asked_again():
    """A planner just (re)started refuses with 'no joint state received yet': asked again, and
    the load goes on once it answers (seen in CI: the first goal of the fault suite)."""
    refusal = ('no joint state received yet (/joint_states); is the simulator or the machine '
               'running? Or give use_start.')
    w = start()
    w.advance(0.7)
    w.goal()
    w.payload()
    w.stamp = w.t
    w.take(w.run.planned(False, refusal, 'load_left', GOAL, None, HOME, 0.0, w.t))
    assert not w.run.finished and 'asking again' in w.run.feedback.text
    w.advance(CFG.replan_interval + 0.1)
    w.planned()
    w.motion()
    w.advance(CFG.dump_dwell)
    w.payload()
    w.planned()
    w.motion()
    assert w.run.result.success, w.run.result.message


def test_a_plan_refused_for_an_obstacle_is_asked_again_a_while():
    """A person at the start: refused, asked again, planned once it has walked on; a pole that
    stays: the goal fails after obstacle_wait with the planner's message."""
    refusal = 'bucket 0.08 m from obstacle 3 at t = 0.04 s of load_left; obstacle 3 is near'
    for walks_on in (True, False):
        w = start()
        w.advance(0.7)
        w.goal()
        w.payload()
        w.stamp = w.t
        w.take(w.run.planned(False, refusal, 'load_left', GOAL, None, HOME, 0.0, w.t))
        assert not w.run.finished and 'asking again' in w.run.feedback.text
        if walks_on:
            w.advance(CFG.replan_interval + 0.1)
            w.planned()
            w.motion()
            w.advance(CFG.dump_dwell)
            w.payload()
            w.planned()
            w.motion()
            assert w.run.result.success, w.run.result.message
            continue
        while not w.run.finished:
            w.advance(CFG.replan_interval + 0.1)
            if not w.run.finished and w.run._plan_pending:
                w.stamp = w.t
                w.take(w.run.planned(False, refusal, 'load_left', GOAL, None, HOME, 0.0, w.t))
        r = w.run.result
        assert not r.success and r.error_code == seq.ERROR_PLANNING
        assert 'refused it for 10 s' in r.message and 'obstacle 3' in r.message, r.message


# --- control that goes away --------------------------------------------------------------------


@pytest.mark.parametrize('label', ['load', 'return'])
def test_a_silent_control_fails_the_goal_at_once(label):
    """No control/status for control_silence during a motion (control was killed): the goal
    fails with ERROR_CONTROL, naming control, and asks nothing more of it."""
    w = _planned(label)
    w.status('executing', 0.3)
    w.heartbeat = None     # control dies
    n = len(w.requests)
    w.advance(CFG.control_silence + 0.2)
    r = w.run.result
    assert w.run.finished and not r.success and r.error_code == seq.ERROR_CONTROL
    assert r.message.startswith('pass 1 of 1: control failed: no control/status for')
    assert f'during the {label}' in r.message
    assert w.requests[n:] == []   # no stop, no plan: nothing for a control that is not there


def test_a_restarted_control_is_not_sent_the_plan_again():
    """A control that started again says holding about no plan: the goal fails at once."""
    w = start()
    w.advance(0.7)
    w.goal()
    w.payload()
    w.planned()
    w.status('executing', 0.4)
    n = len(w.requests)
    w.status('holding', stamp=0.0)
    r = w.run.result
    assert w.run.finished and r.error_code == seq.ERROR_CONTROL
    assert 'the control process restarted' in r.message and w.requests[n:] == []


def test_a_status_about_another_plan_before_ours_ran_is_not_a_restart():
    w = start()
    w.advance(0.7)
    w.goal()
    w.payload()
    w.planned()
    w.status('holding', stamp=0.0)   # the status of before the plan arrived at control
    assert not w.run.finished
    w.motion()
    assert w.run.feedback.phase_name == 'dump'


def test_a_stale_status_with_the_new_plans_stamp_is_not_about_it():
    """After a simulator reset the same load plan comes with the same trajectory stamp; the
    status of a control that aborted the last one (holding, with that stamp, stamped before the
    new plan was answered, or in the old time base) must not fail the new one (fault suite,
    sim_restart at 0.78)."""
    for stale_at in (-0.3, +4.0):            # before the plan; in an older, later time base
        w = start()
        w.advance(0.7)
        w.goal()
        w.payload()
        w.take(w.run.control('holding', w.t, 'sim time jumped back: holding', [0.0] * 4, 0.8,
                             0.0, 0.0, w.t, w.t + stale_at))
        w.planned()                          # stamped w.t: the stale status's trajectory stamp
        assert not w.run.finished, w.run.result.message
        w.motion()
        assert w.run.feedback.phase_name == 'dump'


def test_a_plan_load_that_never_answers_fails_naming_the_planner():
    w = start()
    w.advance(0.7)
    w.goal()
    w.payload()
    w.advance(CFG.motion_timeout + 0.1)
    assert w.run.feedback.phase_name == 'stopping' and w.last(seq.Stop) is not None
    w.take(w.run.stopped(True, 'stopped at t = 1', w.t))
    assert not w.run.finished     # a late plan would have to be stopped too: wait a while
    w.advance(CFG.service_timeout + 0.1)
    r = w.run.result
    assert r.error_code == seq.ERROR_PLANNING and 'planner failed: plan_load (load) did not ' \
        'answer within 40 s' in r.message


# --- the whole truck (a goal with dig) ---------------------------------------------------------
def _pile_state(t: float):
    """A perceived pile: a cone of 1.8 m at (9.5, -1.5) m with 30 deg slopes."""
    from excavator_task.whole_truck import MapState
    x0, y0, res = 3.1, -7.9, 0.2
    gx, gy = np.meshgrid(x0 + res * np.arange(60), y0 + res * np.arange(70))
    h = np.clip(1.8 - math.tan(math.radians(30.0)) * np.hypot(gx - 9.5, gy + 1.5), 0.0, 1.8)
    return MapState(t, 'base_link', x0, y0, res, h)


def _bed_state(t: float, kg: float):
    from excavator_task.whole_truck import MapState
    h = np.full((11, 26), kg / 1600.0 / (5.2 * 2.2))
    return MapState(t, 'truck', -2.5, -1.05, 0.2, h, mass_kg=kg)


def test_the_whole_truck_digs_each_bucket_and_stops_when_the_bed_is_full():
    w = World(seq.LoadSequence(*seq.passes_for(0, 4000.0, CFG, dig=True), config=CFG,
                               target_kg=4000.0), 10.0)
    assert w.run.feedback.passes_goal == math.ceil(4000.0 / 1600.0) + 1
    w.take(w.run.pile_map(_pile_state(w.t)))
    w.take(w.run.start(w.t))
    bed = 0.0
    for n in range(1, 4):
        w.advance(0.7)
        w.take(w.run.pile_map(_pile_state(w.t)))
        w.take(w.run.bed_map(_bed_state(w.t, bed)))
        w.goal()
        if n == 1:   # first the approach to the first cut's entry, the bucket empty
            assert w.phases[-1] == 'approach' and w.last(seq.SetPayload) == seq.SetPayload(0.0)
            w.payload()
            plan = w.last(seq.Plan)
            assert plan.label == 'approach' and plan.primitive == 'approach' and plan.bucket_empty
            assert plan.goal[3] == pytest.approx(1.2)   # teeth down at the entry
            w.planned(duration=2.0)
            w.motion(2.0)
        else:        # the return left the bucket at the next entry: the dig at once
            assert w.phases[-1] == 'dig'
            w.payload()
        dig = w.last(seq.Plan)
        assert dig.label == 'dig' and dig.primitive == 'dig' and dig.bucket_empty
        assert not dig.use_goal   # the planner's: the demonstration's end, turned with the entry
        # The fill: a full bucket, the last one what is left (at least 35 % of a bucket).
        assert dig.fill_kg == pytest.approx(min(1600.0, max(4000.0 - bed, 560.0)))
        w.take(w.run.planned(True, 'planned dig', 'dig', dig.goal, w.t, HOME, 6.0, w.t, 6.0,
                             dig.fill_kg * 0.98))
        w.stamp = w.t
        w.motion(6.0)
        # dig -> load: a full bucket's feed-forward, to a dump spot on the bed's map
        assert w.phases[-1] == 'load' and w.last(seq.SetPayload) == seq.SetPayload(1600.0)
        w.payload()
        load = w.last(seq.Plan)
        assert load.label == 'load' and load.fill_kg == 0.0
        w.planned()
        w.motion()
        w.advance(CFG.dump_dwell)
        bed += dig.fill_kg
        w.take(w.run.bed_map(_bed_state(w.t, bed)))   # perception sees the bucket in the bed
        w.payload()
        ret = w.last(seq.Plan)
        assert ret.label == 'return' and ret.goal[3] == pytest.approx(1.2)  # to the next entry
        w.planned()
        w.motion()
        if w.run.finished:
            break
    r = w.run.result
    assert w.run.finished and r.success, r.message
    assert r.passes == 3 and 'the truck is full' in r.message
    assert r.dig_fills == [1600.0, 1600.0, pytest.approx(800.0)]
    assert r.dig_predicted == [pytest.approx(f * 0.98) for f in r.dig_fills]
    assert r.bed_masses == [1600.0, 3200.0, 4000.0]
    assert len(r.dig_times) == 3 and len(r.cycle_times) == 3
    assert 'approach' in w.phases and 'dig' in w.phases


def _at_the_first_approach(cfg):
    """A whole-truck goal of 4000 kg, the maps perceived and the pass begun: the approach's
    payload_kg is answered (the next request is the approach's plan, or its scouting)."""
    w = World(seq.LoadSequence(*seq.passes_for(0, 4000.0, cfg, dig=True), config=cfg,
                               target_kg=4000.0), 10.0)
    w.take(w.run.pile_map(_pile_state(w.t)))
    w.take(w.run.start(w.t))
    w.advance(0.7)
    w.take(w.run.pile_map(_pile_state(w.t)))
    w.take(w.run.bed_map(_bed_state(w.t, 0.0)))
    w.goal()
    w.payload()
    return w


def _dug(cfg, refusals=()):
    """(world, the dig's Plan): as _at_the_first_approach, then the approach and a dig (1500 kg
    predicted) done, and the load's payload_kg answered, the checks of the way back from the
    dump spots refused with `refusals` (the next request is the load's plan)."""
    w = _at_the_first_approach(cfg)
    w.planned(duration=2.0)                                   # the approach
    w.motion(2.0)
    w.payload()
    dig = w.last(seq.Plan)
    w.take(w.run.planned(True, 'planned dig', 'dig', dig.goal, w.t, HOME, 6.0, w.t, 6.0, 1500.0))
    w.stamp = w.t
    w.motion(6.0)
    w.check_refusals = list(refusals)
    w.payload()
    return w, dig


def _at_the_first_load(cfg):
    """_dug's world, every way back clear."""
    return _dug(cfg)[0]


def test_a_load_refused_for_the_truck_at_its_dump_spot_tries_the_next_spot():
    """Seen in an evaluation: from a dig at the pile's far side, the load to the chosen spot
    crossed the bed's near wall and no bend helped; another spot of the bed can be reached
    clear of it. Every spot refused: the refusal is handled as before (wait, then fail)."""
    w = _at_the_first_load(CFG)
    refusal = ('no plan of load_left keeps 0.15 m from truck bed_wall_left: the path comes '
               'within -0.17 m of it (bucket, t = 2.76 s); bends tried: lift +0.25 m: out of '
               'reach.')
    goals = []
    for _ in range(seq.DUMP_SPOTS):
        load = w.last(seq.Plan)
        assert load.label == 'load'
        goals.append(tuple(load.goal))
        w.take(w.run.planned(False, refusal, 'load_left', load.goal, w.t, HOME, 0.0, w.t))
        assert not w.run.finished
    assert len(set(goals)) == seq.DUMP_SPOTS                   # each spot once
    assert sum('cannot be planned clear of the truck' in t for t in w.texts) == seq.DUMP_SPOTS - 1
    # The last spot refused too: as any refusal for what is in the way, asked again, then it
    # fails with the planner's message.
    w.advance(CFG.obstacle_wait + 2.0 * CFG.replan_interval)
    for _ in range(int(CFG.obstacle_wait / CFG.replan_interval) + 3):
        if w.run.finished:
            break
        plan = w.last(seq.Plan)
        w.take(w.run.planned(False, refusal, 'load_left', plan.goal, w.t, HOME, 0.0, w.t))
        w.advance(CFG.replan_interval)
    assert w.run.finished and 'bed_wall_left' in w.run.result.message


def test_a_load_refused_for_the_reach_at_its_dump_spot_tries_the_next_spot():
    """Seen in an evaluation (a truck parked close, turned 12 deg): the spot towards its
    tailgate put the dump goal out of the boom's reach; the bed's other spots are within it."""
    w = _at_the_first_load(CFG)
    load = w.last(seq.Plan)
    refusal = ('the goal [0.472, 4.148, 4.758, 0.6] cannot be reached: target (x, y, z) = '
               '(0.4717, 4.148, 4.758) m needs boom_joint = -1.174 rad, past its lower limit '
               '-1.135 rad')
    w.take(w.run.planned(False, refusal, 'load_left', load.goal, w.t, HOME, 0.0, w.t))
    assert not w.run.finished
    again = w.last(seq.Plan)
    assert again.label == 'load' and tuple(again.goal) != tuple(load.goal)
    assert any('cannot be planned within the reach' in t for t in w.texts)
    # Planned there: the load goes on.
    w.take(w.run.planned(True, 'planned load_left', 'load_left', again.goal, w.t, HOME, 4.0,
                         w.t))
    assert not w.run.finished and w.run.result.goal == list(again.goal)


WALL_REFUSAL = ('no plan of return_left keeps 0.15 m from truck bed_wall_left: the path comes '
                'within 0.04 m of it (bucket, t = 1.12 s); bends tried: lift +0.25 m: out of '
                'reach')


def test_a_dump_spot_whose_way_back_is_refused_for_the_truck_is_not_loaded_to():
    """Seen in an evaluation (the truck on the right): the load to the spot towards the
    tailgate was clear, but no return from it kept clear of the bed's near wall, and the arm
    stayed over the bed until the goal failed. The way back is planned first, not executed."""
    w, dig = _dug(CFG, [WALL_REFUSAL])
    assert len(w.checks) == 2 and w.checks[0].start != w.checks[1].start   # another spot
    first = w.checks[0]
    assert first.primitive == 'return_left' and first.use_goal
    assert list(first.goal) == [float(v) for v in dig.goal[:3]] + [CFG.return_pitch]
    load = w.last(seq.Plan)
    assert load.label == 'load' and list(load.goal) == list(w.checks[1].start)
    assert any('the way back from the spot' in t for t in w.texts)
    assert not w.run.finished


def test_the_way_back_refused_from_every_spot_still_loads_to_the_last():
    """Nothing better left: the load goes to the last spot, as before the check (the return
    has its own fallbacks)."""
    w, _ = _dug(CFG, [WALL_REFUSAL] * seq.DUMP_SPOTS)
    assert len(w.checks) == seq.DUMP_SPOTS
    assert len({tuple(c.start) for c in w.checks}) == seq.DUMP_SPOTS
    load = w.last(seq.Plan)
    assert load.label == 'load' and list(load.goal) == list(w.checks[-1].start)
    # Off: no check.
    w, _ = _dug(replace(CFG, check_return=False), [WALL_REFUSAL])
    assert not w.checks and w.last(seq.Plan).label == 'load'


CAB_REFUSAL = ('no plan of return_right keeps 0.15 m from truck cab: the path comes within '
               '-0.17 m of it (bucket, t = 1.56 s); bends tried: lift +0.25 m: out of reach.')


@pytest.mark.parametrize('refusal', ['no such goal', CAB_REFUSAL])
def test_a_return_to_an_entry_out_of_reach_goes_back_to_where_the_load_started(refusal):
    """A pile near the machine: the return straight to the next entry can leave the reach
    (boom_joint past its limit, seen in a run); the return goes to where the load started,
    and the next pass first approaches its entry. So does a return refused for the truck's
    cab (from the dump spot nearest it, seen in an evaluation), at once: the truck does not
    walk away as a person would."""
    w = _at_the_first_load(CFG)
    w.planned()                                               # the load, from HOME
    w.motion()
    w.advance(CFG.dump_dwell)
    w.payload()
    to_entry = w.last(seq.Plan)
    assert to_entry.label == 'return' and to_entry.goal[3] == pytest.approx(1.2)
    n = len(w.requests)
    w.take(w.run.planned(False, refusal, 'return_left', to_entry.goal, w.t, HOME, 0.0, w.t))
    assert not w.run.finished, w.run.result.message
    home = w.last(seq.Plan)
    assert len(w.requests) == n + 1 and home.label == 'return'
    assert list(home.goal[:3]) == pytest.approx(list(HOME[:3])), home.goal
    w.planned()
    w.motion()
    assert w.run.result.passes == 1 and not w.run.finished
    w.advance(0.7)
    w.take(w.run.pile_map(_pile_state(w.t)))
    w.goal()
    assert w.phases[-1] == 'approach', w.phases              # not at the entry: approach first
    w.payload()
    assert w.last(seq.Plan).label == 'approach'


def test_the_next_cut_is_the_scouted_entry_predicted_to_fill_most():
    """scout_entries 3: before the approach and before each return to the next cut, a dig is
    planned (not executed) from each of the best three entries (on rays not just cut), with the
    most a cut is fitted to; the motion goes to the one predicted to fill most, and a scout
    that fails counts 0."""
    cfg = replace(CFG, scout_entries=3)
    w = _at_the_first_approach(cfg)

    def scout(fills, oks=(True, True, True)):
        starts = []
        for kg, ok in zip(fills, oks):
            plan = w.last(seq.Plan)
            assert plan.label == 'scout' and not plan.execute and plan.use_start
            assert plan.primitive == 'dig' and plan.fill_kg == pytest.approx(1.15 * 1600.0)
            starts.append(list(plan.start))
            w.take(w.run.planned(ok, 'planned dig' if ok else 'out of reach', 'dig', [0.0] * 4,
                                 w.t, plan.start, 6.0, w.t, 6.0, kg if ok else math.nan))
        assert len({tuple(s) for s in starts}) == len(fills)    # distinct entries
        return starts

    starts = scout([900.0, 1700.0, 1200.0])
    approach = w.last(seq.Plan)
    assert approach.label == 'approach' and list(approach.goal) == pytest.approx(starts[1])
    w.planned(duration=2.0)
    w.motion(2.0)
    w.payload()
    dig = w.last(seq.Plan)
    assert dig.label == 'dig' and dig.execute and not dig.use_start
    w.take(w.run.planned(True, 'planned dig', 'dig', dig.goal, w.t, starts[1], 6.0, w.t, 6.0,
                         1600.0))
    w.stamp = w.t
    w.motion(6.0)
    w.payload()
    w.planned()                                               # the load
    w.motion()
    w.advance(cfg.dump_dwell)
    w.take(w.run.pile_map(_pile_state(w.t)))
    w.payload()
    # Two now: the ray just cut is not dug again (avoid_cuts); the better one fails to plan.
    starts = scout([1000.0, 1800.0], oks=(True, False))
    ret = w.last(seq.Plan)
    assert ret.label == 'return' and list(ret.goal) == pytest.approx(starts[0])
    assert any('predicted fills' in fb for fb in w.texts), w.texts


class _Scale:
    """A weigher that reads what it is told (excavator_control.weighing's PayloadWeigher is
    tested against the dynamics themselves, test_weighing.py); it records what it was fed."""

    def __init__(self, readings):
        from excavator_control.weighing import Weighing
        self.readings = [None if kg is None else Weighing(kg, (0.0, 0.0), 'mass and centre',
                                                          100, 3.0, 0.0) for kg in readings]
        self.fed = []
        self.batch = []

    def add(self, t, q, qd, tau):
        self.batch.append(t)

    def estimate(self):
        self.fed.append(list(self.batch))
        return self.readings.pop(0)

    def reset(self):
        self.batch = []


def test_the_whole_truck_counts_the_loads_weighed_in_their_swings():
    """With a weigher, the bed's estimate is the sum of the loads weighed during the load
    motions (joint samples elsewhere are not fed); perception's bed mass is reported but does
    not decide. A load too short to weigh counts as the cut's fitted fill."""
    scale = _Scale([1500.0, None, 1300.0])
    w = World(seq.LoadSequence(*seq.passes_for(0, 4000.0, CFG, dig=True), config=CFG,
                               target_kg=4000.0, weigher=scale), 10.0)
    w.take(w.run.pile_map(_pile_state(w.t)))
    w.take(w.run.start(w.t))
    js = ([0.0] * 4, [0.0] * 4, [0.0] * 4)
    for n in range(1, 4):
        w.advance(0.7)
        w.take(w.run.pile_map(_pile_state(w.t)))
        w.take(w.run.bed_map(_bed_state(w.t, 100.0 * n)))   # perception: far too little
        w.goal()
        if n == 1:
            w.payload()
            w.planned(duration=2.0)
            w.motion(2.0)
        else:
            w.payload()
        dig = w.last(seq.Plan)
        if n == 2:   # the first cut took 1500 of the 1600 kg predicted: the next asks more
            assert dig.fill_kg == pytest.approx(min(1600.0 / (1500.0 / 1600.0),
                                                    CFG.fill_request_max * 1600.0))
        w.take(w.run.planned(True, 'planned dig', 'dig', dig.goal, w.t, HOME, 6.0, w.t, 6.0,
                             dig.fill_kg))
        w.stamp = w.t
        w.run.joint_state(w.t + 0.1, *js)         # digging: not weighed
        w.motion(6.0)
        w.payload()
        w.planned()
        w.run.joint_state(w.t + 0.1, *js)         # the load motion: weighed
        w.run.joint_state(w.t + 0.2, *js)
        w.motion()
        w.advance(CFG.dump_dwell)
        w.payload()
        w.planned()
        w.run.joint_state(w.t + 0.1, *js)         # the return: not weighed
        w.motion()
        if w.run.finished:
            break
    r = w.run.result
    assert w.run.finished and r.success, r.message
    assert r.passes == 3 and 'the truck is full: 4400 kg in the bed (weighed' in r.message
    assert [len(b) for b in scale.fed] == [2, 2, 2]
    assert r.weighed == [1500.0, 1600.0, 1300.0]   # the second: its fitted fill
    assert r.bed_masses == [100.0, 200.0, 300.0]   # perception's, reported
    assert r.bed_mass_kg == pytest.approx(4400.0)


def test_the_whole_truck_without_a_pile_map_fails_naming_the_terrain_node():
    w = World(seq.LoadSequence(4, config=CFG, target_kg=4000.0), 10.0)
    w.take(w.run.start(w.t))
    w.advance(0.7)
    w.goal()
    assert w.run.finished and w.run.result.error_code == seq.ERROR_PERCEPTION
    assert 'terrain node' in w.run.result.message
    n, why = seq.passes_for(0, 0.0, CFG, dig=True)
    assert n == 0 and 'rated' in why
