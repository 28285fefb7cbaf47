"""The phases of loading a truck, pass by pass, as a state machine (no rclpy).

The load_truck node (load_truck_node.py) turns messages and service answers into calls of a
LoadSequence, and the Requests it returns into service calls; every decision is made here. One
pass, as excavator_bringup's load_run did it before the action existed:

    perceive  wait for a fresh dump goal on truck/load_goal (stamped at least goal_settle after
              the pass began, at most goal_fresh old)
    load      control's payload_kg := full_bucket_kg (the feed-forward of a full bucket), then
              plan_load with execute (the primitive of the goal, or by the truck's side) and the
              timing (optimal: TOPP-RA along the DMP's path); wait for control's `done` about
              that plan
    dump      the dump dwell: dump_dwell [s] of sim time for the bucket to empty over the bed;
              the bed's estimate grows by full_bucket_kg
    return    payload_kg := 0, then plan_load with execute of return_<side> to where the load
              started, its pitch return_pitch (the bucket opened for the next cut), the timing
              (with the demonstration's: time_scale return_time_scale), bucket_empty; wait for
              control's `done`
    pass_done the pass is over; the next one begins, or the goal succeeds

A truck that moves during the load (perceived goal_moved or farther from where it was when
the load was planned) stops the arm (control/stop); once perception's goal is steady again (two
in a row within goal_steady, stamped goal_settle after the stop), the load is planned again
from where the arm stands, to the new goal.

A protective stop (control's `protective`: something entered the field the plan would sweep)
does not end the goal: the motion waits until control says the field is clear (`stopped`), then
the same motion is planned again from where the arm stands, to the same goal (the planner bends
it around what it sees, or refuses: then it is asked again every replan_interval), for up to
protective_timeout [s] of sim time. A plan refused for something in the way (a person at the
start, an obstacle the path cannot be bent around) is asked for again the same way, for up to
obstacle_wait [s]: a person walks on; a pole stays, and the goal then fails with the
planner's message. So is a refusal by a planner that has not heard a joint state yet (it has
just started or restarted).

Inputs, each with the sim time `now` [s]: start, tick (the clock), load_goal (perception),
payload_set and planned (service answers), control (control/status), cancel and stopped (the
control/stop answer). Each returns the Requests for the node to carry out, in order. `feedback`
is what the action's feedback says now, and `emitted` the feedback to publish (each change of
phase or text, in order; the node empties it); `result`, once `finished`, its result.

It knows only what the autonomy knows: perception's goal and maps, the plans, control/status,
joint_states and sim time. The mass in the bed is an estimate: full_bucket_kg per pass dumped;
the whole truck (a target_kg and a weigher) sums the loads weighed from the joints' efforts
during each load motion (excavator_control/weighing.py), as an excavator's on-board weighing
does; without a weigher it takes perception/bed_map's mass.
Cancel: control/stop (the arm brought to rest, then the brakes hold), asked again if a plan
that was being planned starts meanwhile; the goal ends once control has answered.

Control that goes away: control/status is a heartbeat (10 Hz of sim time). While a motion is
awaited, no status for control_silence [s] of sim time, or a status about no plan from a
control that had the plan (a control process that started again holds the pose where it finds
the arm, without the plan), ends the goal at once with ERROR_CONTROL: nothing is asked of a
control that is not there, and nothing is sent again to one that restarted (the arm is held:
without commands by the brakes, then by the new control). The next goal starts from where the
arm stands.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
from typing import Any, List, Optional, Sequence, Tuple

import numpy as np

from .whole_truck import (choose_dump_spot, choose_entries, dump_goal, DumpConfig, fill_for_pass,
                          fill_request, MapState, truck_full)

# The phases, in the order of LoadTruck.Feedback's PHASE_ constants.
PHASES = ('perceive', 'load', 'dump', 'return', 'pass_done', 'stopping', 'dig', 'approach')
PERCEIVE, LOAD, DUMP, RETURN, PASS_DONE, STOPPING, DIG, APPROACH = range(len(PHASES))
LABELS = {LOAD: 'load', RETURN: 'return', DIG: 'dig', APPROACH: 'approach'}
# LoadTruck.Result's ERROR_ constants.
ERROR_NONE, ERROR_INVALID_GOAL, ERROR_BUSY, ERROR_PERCEPTION, ERROR_PLANNING, ERROR_CONTROL, \
    ERROR_CANCELED = range(7)
# Control's states (ControlStatus's constants, by the supervisor's names). About the plan
# awaited, any state but these ends it as a failure (rejected, stopped, estop, watchdog, teleop;
# holding: dropped, e.g. by a reset of the sim).
EXECUTING, DONE_STATE, PROTECTIVE, STOPPED_STATE = 'executing', 'done', 'protective', 'stopped'
SIDES = ('left', 'right')
# Control's state while it cannot take a plan yet (no joint state, or the arm still coming to
# rest at start-up): a pass waits for it to pass, within goal_timeout, before it is planned.
CONTROL_NOT_READY = 'idle'
FOLLOW = -1   # after the stop: the truck moved, load to where it is now
# plan_load's refusals for something in the way (avoid.py) say this: asked again a while.
OBSTACLE_REFUSAL = ' m from '
# Refusals that may pass by themselves, asked again for obstacle_wait: something in the way, and
# a planner that has not heard a joint state yet (it has just started, or restarted).
WAIT_REFUSALS = (OBSTACLE_REFUSAL, 'no joint state received yet')
# A plan refused for the perceived truck's own bodies (avoid.py: "... m from truck bed_wall_left"):
# the whole truck's load tries its other dump spots before it waits.
TRUCK_REFUSAL = ' m from truck '
# A load refused because its dump goal or its path leaves the reach or the joint limits
# (planner.py's messages): a spot near the swing axis of a truck parked close and turned can be
# out of reach where the bed's other spots are not; tried as TRUCK_REFUSAL.
REACH_REFUSALS = ('cannot be reached', "leaves the machine's reach")
DUMP_SPOTS = len(DumpConfig().x_spots) * len(DumpConfig().y_spots)
JOINT_NAMES = ('swing_joint', 'boom_joint', 'stick_joint', 'bucket_joint')   # joint_states'


@dataclass
class TaskConfig:
    """Times are sim time [s]; units in brackets."""

    full_bucket_kg: float = 1600.0   # [kg] a full bucket: control's payload_kg for the load, and
    # what each dump adds to the bed's estimate
    max_passes: int = 20             # [-] goals asking for more are refused
    goal_timeout: float = 20.0       # [s] for a fresh dump goal
    goal_fresh: float = 1.0          # [s] a goal counts as fresh within this of now
    goal_settle: float = 0.5         # [s] and only from data this long after the pass began
    service_timeout: float = 10.0    # [s] for control to answer payload_kg or the stop
    motion_timeout: float = 40.0     # [s] from plan_load's call to control's `done`
    dump_dwell: float = 0.8          # [s] after the load motion, for the bucket to empty
    timing: str = 'optimal'          # plan_load's timing of both motions: 'optimal' (TOPP-RA
    # along the DMP's path, within the limits) or 'demonstration' (the paper's uniform tau)
    return_time_scale: float = 0.8   # [-] the return's duration over its demonstration's (with
    # the demonstration's timing only)
    return_pitch: float = 2.2        # [rad] q at the end of the return: the bucket opened
    protective_timeout: float = 60.0  # [s] a motion stopped by the protective field may wait
    # this long for the field to clear and a plan around what is there
    replan_interval: float = 1.0     # [s] between plan_load calls while none clears
    obstacle_wait: float = 10.0      # [s] a plan refused for an obstacle in the way is asked
    # for again (every replan_interval) this long before the goal fails (0: at once)
    goal_moved: float = 0.3          # [m] the perceived truck this far from where it was when
    # the load was planned stops the load, which is planned again once the goal is steady
    goal_steady: float = 0.03        # [m] ... steady: two goals in a row this close
    stop_settle: float = 0.5         # [s] after the stop, before goal_settle begins (the arm
    # comes to rest within about 0.85 s of a stop from full swing speed)
    control_silence: float = 1.0     # [s] no control/status (a 10 Hz heartbeat) this long
    # during a motion: control is down, the goal fails (ERROR_CONTROL)
    # The whole truck (a goal with dig): each pass digs its bucket from the pile.
    dig_primitive: str = 'dig'       # the dig, from the entry to where the load starts
    approach_primitive: str = 'approach'  # the first pass's move to the first entry
    map_max_age: float = 30.0        # [s] a pile or bed map older than this is not used
    dig_zone: Tuple[float, float, float] = (0.0, 0.0, 0.0)  # x, y, radius [m]: the soil to dig
    # (choose_entry looks only there); radius 0: anywhere
    avoid_cuts: int = 2              # the last this many cuts' corridors are not dug again
    fill_tolerance: float = 0.03     # [-] the truck is full at (1 - this) x the target
    take_memory: int = 3             # the cut is asked for the fill wanted over the median of
    # what the last this many cuts took (weighed) of their predicted fills (0: not corrected)
    take_prior: float = 1.0          # [-] what a cut takes of its prediction before any is
    # weighed (whole_truck.fill_request; 1: no correction)
    fill_request_max: float = 1.15   # [-] of full_bucket_kg: the most a cut is fitted to (the
    # bucket's heaped capacity: the planner refuses more). Tried lower (run_demo.sh,
    # 2026-12-24): a cut fitted to the brim overflows as it is dragged and curled (1 to 7
    # particles of 16 kg off the pile's field at the end of a dig fitted to 1840 kg), but at
    # 1.05 and 1.10 two trucks took 11 passes, the most allowed (fill factor 0.84), and spilled
    # 0.7 and 2.3 %: no clear gain in spill for a pass more
    check_return: bool = True        # the whole truck: before a load to a dump spot, plan the
    # way back from it (to where the load starts) without executing it; refused for the truck:
    # another spot (a return that no bend keeps clear would leave the arm over the bed)
    scout_entries: int = 1           # the best this many entries (whole_truck.choose_entries)
    # are each planned as a dig (not executed) and the one predicted to fill most is dug; 1:
    # the corridor's best, not planned first


@dataclass
class SetPayload:
    """Set control's payload_kg [kg] (joint_controller's parameter); answer with payload_set."""

    kg: float


@dataclass
class Plan:
    """Call plan_load; answer with planned. label: 'approach', 'dig', 'load', 'return', or
    'scout' (a dig from a candidate entry, planned for its predicted fill, not executed), or
    'check' (the whole truck's way back from a dump spot, planned before the load to it, not
    executed)."""

    label: str
    primitive: str = ''
    use_goal: bool = False
    goal: Sequence[float] = (0.0, 0.0, 0.0, 0.0)   # x, y, z [m], q [rad]
    time_scale: float = 0.0
    bucket_empty: bool = False
    timing: str = 'optimal'         # 'optimal' or 'demonstration'
    fill_kg: float = 0.0            # a dig: the mass [kg] its cut is fitted to take
    execute: bool = True            # false: planned only (a scout)
    use_start: bool = False         # true: from `start`, not from where the arm stands
    start: Sequence[float] = (0.0, 0.0, 0.0, 0.0)  # x, y, z [m], q [rad]


@dataclass
class Stop:
    """Call control/stop; answer with stopped."""


@dataclass
class Feedback:
    phase: int = PERCEIVE
    text: str = ''
    pass_number: int = 0
    passes_goal: int = 0
    bed_mass_kg: float = 0.0        # [kg] estimate
    tracking_error: float = 0.0     # [m] from control/status
    pitch_error: float = 0.0        # [rad]
    progress: float = 0.0           # [0, 1]

    @property
    def phase_name(self) -> str:
        return PHASES[self.phase]


@dataclass
class Result:
    success: bool = False
    error_code: int = ERROR_NONE
    message: str = ''
    passes_goal: int = 0
    passes: int = 0
    primitive: str = ''
    goal: List[float] = field(default_factory=lambda: [math.nan] * 4)
    bed_mass_kg: float = 0.0        # [kg] estimate
    cycle_times: List[float] = field(default_factory=list)   # [s]
    cycle_bounds: List[float] = field(default_factory=list)  # [s] the limits' least time for
    # the load and the return along their paths, plus the dump dwell
    load_times: List[float] = field(default_factory=list)    # [s]
    tracking_rms: float = math.nan  # [m]
    tracking_max: float = math.nan  # [m]
    final_error: float = math.nan   # [m]
    # The whole truck, per pass: the dig's motion time [s], the fill it was fitted to and the
    # planner's prediction [kg], the perceived bed mass after the pass [kg].
    dig_times: List[float] = field(default_factory=list)
    dig_fills: List[float] = field(default_factory=list)
    dig_predicted: List[float] = field(default_factory=list)
    bed_masses: List[float] = field(default_factory=list)
    weighed: List[float] = field(default_factory=list)   # [kg] each load, weighed in its swing


def plural(n: int, word: str = 'pass') -> str:
    return f'{n} {word}' + ('' if n == 1 else 'es' if word.endswith('s') else 's')


def passes_for(passes: int, target_mass_kg: float, config: TaskConfig, dig: bool = False):
    """(passes, None) for a goal, or (0, why it is refused). passes > 0 wins over the mass.
    With dig (the whole truck), target_mass_kg is needed and the passes are at most
    ceil(target / full bucket) + 1 (the last may take less than a full bucket)."""
    if passes < 0:
        return 0, f'passes must be >= 0, got {passes}'
    if dig:
        if not math.isfinite(target_mass_kg) or target_mass_kg <= 0.0:
            return 0, ('the whole truck (dig) needs target_mass_kg > 0 [kg] (the rated '
                       f'payload of the truck); got {target_mass_kg:g}')
        most = math.ceil(target_mass_kg / config.full_bucket_kg - 1e-9) + 1
        passes = min(passes, most) if passes > 0 else most
        if passes > config.max_passes:
            return 0, (f'{target_mass_kg:g} kg needs up to {most} passes; at most max_passes '
                       f'{config.max_passes} are allowed')
        return passes, None
    if passes == 0:
        if not math.isfinite(target_mass_kg) or target_mass_kg <= 0.0:
            return 0, ('give passes > 0, or target_mass_kg > 0 [kg] with passes 0 (passes wins '
                       f'when both are given); got passes 0 and target_mass_kg '
                       f'{target_mass_kg:g}')
        passes = math.ceil(target_mass_kg / config.full_bucket_kg - 1e-9)
        how = (f'{target_mass_kg:g} kg at {config.full_bucket_kg:g} kg a bucket (full_bucket_kg) '
               f'needs {passes} passes')
    else:
        how = f'{passes} passes'
    if passes > config.max_passes:
        return 0, f'{how}; at most max_passes {config.max_passes} are allowed'
    return passes, None


def return_side(primitive: str, side: str) -> str:
    """The return's side: the load primitive's suffix (load_left -> left), else the truck's."""
    suffix = primitive.rsplit('_', 1)[-1] if '_' in primitive else ''
    return suffix if suffix in SIDES else side


def primitive_problem(primitive: str, names: Sequence[str]) -> Optional[str]:
    """Why the library (its entries' names) cannot serve a goal's primitive, or None."""
    if not primitive:
        return None
    if primitive not in names:
        return (f'unknown primitive {primitive!r}: the library has {sorted(names)}; leave it '
                "empty to choose by the truck's side")
    side = return_side(primitive, '')
    if side and f'return_{side}' not in names:
        return f'the library has no return_{side} for {primitive!r}'
    return None


class LoadSequence:
    """One LoadTruck goal: passes of perceive, load, dump, return."""

    def __init__(self, passes: int, primitive: str = '', config: Optional[TaskConfig] = None,
                 target_kg: Optional[float] = None, weigher: Any = None):
        self.config = config or TaskConfig()
        self.primitive = primitive
        # The whole truck: dig each bucket, until target_kg [kg] is in the bed: the sum of the
        # loads weighed in their swings (weigher: excavator_control.weighing.PayloadWeigher)
        # or, without a weigher, perception/bed_map's mass.
        self.target_kg = target_kg
        self.weigher = weigher
        self._weighed_kg = 0.0        # [kg] the loads dumped, as weighed
        self.perceived_kg = math.nan  # [kg] perception/bed_map's newest mass
        self._pile: Optional[MapState] = None   # perception's newest pile map
        self._bed: Optional[MapState] = None    # and bed map
        self._at_entry = False        # the arm stands at the next cut's entry
        self._return_to_entry = True  # this pass's return goes to the next cut's entry (False:
        # that could not be planned; back to where the load started, then the approach)
        self._entry = None            # the entry chosen (whole_truck.DigChoice)
        self._scouts: List[Any] = []  # candidate entries being planned (scout_entries > 1)
        self._scouted: List[float] = []   # [kg] their predicted fills so far
        self._dig_end: Optional[List[float]] = None   # the pass's dig's goal: the load's start
        self._check_load: Optional[Plan] = None   # the load, while the way back is checked
        self._fill = 0.0              # [kg] the pass's cut is fitted to this
        self._want = 0.0              # [kg] and the bucket should hold this
        self._takes: List[float] = []  # each weighed load over its cut's predicted fill
        self._t_dig = 0.0             # [s] when the dig was asked for
        self._truck_yaw = 0.0         # [rad] the perceived truck's
        self._cut_angles: List[float] = []  # [rad] of the cuts made, in order
        self._predicted = math.nan    # [kg] the dig plan's predicted fill
        self._spot = (0.0, 0.0)       # [m] the pass's dump spot in the truck frame
        self._dumps: List[Tuple[float, float, float]] = []   # each dump's spot [m] and kg
        self._refused_spots: List[Tuple[float, float]] = []  # this pass's, for the truck
        self.feedback = Feedback(passes_goal=passes)
        self.result = Result(passes_goal=passes, primitive=primitive)
        self.finished = False
        self.emitted: List[Feedback] = []   # to publish, in order
        self._step = ''               # what is awaited within the phase
        self._deadline = math.inf     # [s] sim time
        self._asked = 0.0             # [s] when the pass began
        self._goal = None             # the newest dump goal: (stamp [s], side, goal)
        self._used = None             # the pass's: (side, goal)
        self._plan_stamp = None       # the trajectory stamp of the motion awaited
        self._plan_at = -math.inf     # [s] when it was answered (sim time)
        self._plan_pending = False    # a plan_load call has not answered yet
        self._status = None           # the newest control status: a dict
        self._t_pass = 0.0            # [s] when the pass's load was planned
        self._bounds = {}             # label: the plan's duration_bound [s]
        self._t_motion = 0.0          # [s] when the motion was asked for
        self._home = None             # task pose where the pass's load started
        self._motions: List[tuple] = []  # (duration [s], rms [m], max [m])
        self._duration = 0.0          # [s] of the motion awaited
        self._after_stop = ERROR_CANCELED  # how the goal ends once the arm is stopped
        self._why = ''                # and why (a timeout)
        self._stop_answer = None      # control/stop's answer, once it came
        self._phase_before_stop = PERCEIVE
        self._stop_time = 0.0         # [s] when the stop was asked for
        self._protected_until = math.inf  # [s] a protective stop's wait ends (fails) then
        self._retry_at = math.inf     # [s] the next plan_load after a refusal while protected
        self.protective_stops = 0     # how many this goal had
        self._waiting = ''            # what the wait in 'protected' is for (a sentence)
        self._refusal = ''            # plan_load's last refusal
        self.truck_moves = 0          # loads stopped because the truck moved
        self._following = False       # the load is planned again after the truck moved
        self._previous_goal = None    # the goal before the newest (steadiness)
        self._heard = 0.0             # [s] the newest control/status, or the motion's start
        self._executed = False        # control said executing about the motion awaited
        self._control_wait = ''       # a fresh goal waits for control to be ready: its status
        self._out: List[Any] = []

    # --- helpers ------------------------------------------------------------------------------
    def _label(self) -> str:
        return LABELS.get(self.feedback.phase, 'return')

    def _enter(self, phase: int, text: str) -> None:
        self.feedback.phase = phase
        self._say(text)

    def _say(self, text: str) -> None:
        self.feedback.text = text
        self.emitted.append(replace(self.feedback))

    def _finish(self, success: bool, code: int, message: str) -> List[Any]:
        r = self.result
        r.success, r.error_code, r.message = success, code, message
        r.bed_mass_kg = self.feedback.bed_mass_kg
        motions = [m for m in self._motions if all(math.isfinite(v) for v in m)]
        total = sum(d for d, _, _ in motions)
        if total > 0.0:
            r.tracking_rms = math.sqrt(sum(d * rms * rms for d, rms, _ in motions) / total)
            r.tracking_max = max(m for _, _, m in motions)
        self.finished = True
        self._deadline = math.inf
        self._step = ''
        return self._out

    def _fail(self, code: int, why: str) -> List[Any]:
        p = self.feedback.pass_number
        return self._finish(False, code, f'pass {p} of {self.feedback.passes_goal}: {why}; '
                            f'{plural(self.result.passes)} done')

    def _begin(self) -> List[Any]:
        self._out = []
        return self._out

    # --- inputs -------------------------------------------------------------------------------
    def start(self, now: float) -> List[Any]:
        """The goal was accepted at sim time now [s]: the first pass begins."""
        self._begin()
        self._next_pass(now)
        return self._out

    def _next_pass(self, now: float) -> None:
        self._return_to_entry = True
        fb = self.feedback
        fb.pass_number += 1
        self._home = None
        self._refused_spots = []
        self._asked = now
        self._used = None
        self._step = 'goal'
        self._deadline = now + self.config.goal_timeout
        self._enter(PERCEIVE, f'pass {fb.pass_number} of {fb.passes_goal}: waiting for a fresh '
                    'dump goal on truck/load_goal')
        self._check_goal(now)

    def tick(self, now: float) -> List[Any]:
        """Sim time advanced to now [s]: fresh goals, the dwell, timeouts."""
        self._begin()
        if self.finished:
            return self._out
        if self._step == 'goal':
            self._check_goal(now)
        elif self._step == 'dwell' and now >= self._deadline:
            self._dumped(now)
        elif self._step == 'protected' and now >= self._retry_at:
            self._retry_at = math.inf
            self._ask_plan(' again', now)
        elif self._step == 'motion' and now - self._heard > self.config.control_silence:
            label = self._label()
            self._fail(ERROR_CONTROL, f'control failed: no control/status for '
                       f'{now - self._heard:.1f} s of sim time during the {label} (limit '
                       f'{self.config.control_silence:g} s): the control process is down or '
                       'hangs; without its commands the brakes hold the arm')
            return self._out
        if not self.finished and now > self._deadline and self._step not in ('dwell', ''):
            self._timeout(now)
        return self._out

    def _timeout(self, now: float) -> None:
        cfg = self.config
        if self._step == 'goal' and self._control_wait:
            self._fail(ERROR_CONTROL, f'control was not ready for a plan within '
                       f'{cfg.goal_timeout:g} s of sim time: it says {self._control_wait}')
        elif self._step == 'goal':
            self._fail(ERROR_PERCEPTION, f'no fresh dump goal within {cfg.goal_timeout:g} s of '
                       "sim time: is the truck in the lasers' view and within reach?")
        elif self._step == 'stop' and self._stop_answer is not None:
            # Control stopped the arm; the plan_load answer awaited never came: end as planned.
            self._end_stop()
        elif self._step == 'stop':
            self._finish(False, ERROR_CANCELED, 'canceled, but control did not answer the stop '
                         f'within {cfg.service_timeout:g} s of sim time: use the emergency '
                         'stop (control/emergency_stop)')
        elif self._step == 'check':
            # The way back not answered in time: the load as before (the return has its own
            # fallbacks).
            self._checked(True, '', now)
        elif self._step == 'scout':
            # A scout not answered in time: choose among those that were (a late answer is
            # only a plan, never executed).
            self._end_scout(now)
        elif self._step == 'payload':
            self._fail(ERROR_PLANNING, 'control did not answer the payload_kg change within '
                       f'{cfg.service_timeout:g} s of sim time')
        elif self._step == 'plan' and not math.isfinite(self._protected_until):
            # plan_load never answered (a planner that died after it was discovered). A late
            # answer may still start its plan: stop the arm as for a motion, then fail.
            label = self._label()
            self._why = (f'planner failed: plan_load ({label}) did not answer within '
                         f'{cfg.motion_timeout:g} s of sim time: is the planner running? the '
                         'arm was stopped')
            self._stop(now, after=ERROR_PLANNING)
        elif self._step == 'protected' or math.isfinite(self._protected_until):
            # Stopped already (the protective stop), or never started: nothing to stop.
            label = self._label()
            last = self._refusal or (self._status['message'] if self._status else '')
            self._fail(ERROR_CONTROL if 'protective' in self._waiting else ERROR_PLANNING,
                       f'the {label}: {self._waiting}: {last}')
        else:  # a motion: stop the arm, then fail
            label = self._label()
            self._why = (f'the {label} motion was not done within {cfg.motion_timeout:g} s of '
                         'sim time; the arm was stopped')
            self._stop(now, after=ERROR_CONTROL)

    def load_goal(self, stamp: float, side: str, goal: Sequence[float], now: float,
                  truck_xy: Optional[Sequence[float]] = None,
                  truck_yaw: float = 0.0) -> List[Any]:
        """truck/load_goal: perception's dump goal, stamped stamp [s], the truck's side, and the
        perceived truck's x, y [m] (None: not given; then the goal's move is watched) and yaw
        [rad] (the dump spots are offsets in its frame)."""
        self._begin()
        self._truck_yaw = float(truck_yaw) if math.isfinite(truck_yaw) else 0.0
        self._previous_goal = self._goal
        where = [float(v) for v in (truck_xy if truck_xy is not None else goal[:2])]
        self._goal = (stamp, side, [float(v) for v in goal], where)
        if self._step == 'goal' and not self.finished:
            self._check_goal(now)
        elif (not self.finished and self.feedback.phase == LOAD and self._used is not None
              and self._step in ('motion', 'plan')):
            moved = float(np.linalg.norm(np.subtract(where, self._used[2])))
            if moved > self.config.goal_moved:
                self.truck_moves += 1
                self._why = f'the truck moved {moved:.2f} m during the load'
                self._stop(now, after=FOLLOW)
        return self._out

    def _check_goal(self, now: float) -> None:
        cfg = self.config
        if self._goal is None:
            return
        stamp, side, goal, where = self._goal
        # Stamps after now come from before a reset of the sim; stamps before the pass began
        # (+ goal_settle) may see the truck where it was before it was moved.
        if not (stamp >= self._asked + cfg.goal_settle and 0.0 <= now - stamp <= cfg.goal_fresh):
            return
        if self._following:   # after the truck moved: two goals in a row close together
            prev = self._previous_goal
            if prev is None or prev[0] < self._asked or \
                    np.linalg.norm(np.subtract(goal[:3], prev[2][:3])) > cfg.goal_steady:
                return
        st = self._status
        if st is not None and st['state'] == CONTROL_NOT_READY:
            # A control that has just started would refuse the plan: wait for it to hold.
            if not self._control_wait:
                self._say(f'waiting for control to be ready ({st["message"]})')
            self._control_wait = f'{st["state"]}: {st["message"]}'
            return
        self._control_wait = ''
        self._used = (side, goal, where)
        self.result.goal = list(goal)
        if self.target_kg is not None:
            self._begin_dig(now)
            return
        self._step = 'payload'
        self._deadline = now + cfg.service_timeout
        self._enter(LOAD, f'truck on the {side}; dump goal {np.round(goal, 3).tolist()}; '
                    f'payload_kg {cfg.full_bucket_kg:g} kg (a full bucket)')
        self._out.append(SetPayload(cfg.full_bucket_kg))

    # --- the whole truck ----------------------------------------------------------------------
    def pile_map(self, state: MapState) -> List[Any]:
        """perception/pile_map: the work area's surface (base_link)."""
        self._begin()
        self._pile = state
        return self._out

    def bed_map(self, state: MapState) -> List[Any]:
        """perception/bed_map: the load in the bed (the truck frame), its mass [kg]."""
        self._begin()
        self._bed = state
        self.perceived_kg = float(state.mass_kg)
        if self.target_kg is not None and self.weigher is None:
            self.feedback.bed_mass_kg = self.perceived_kg
        return self._out

    def joint_state(self, t: float, q: Sequence[float], qd: Sequence[float],
                    tau: Sequence[float]) -> None:
        """joint_states (sim time [s], positions, velocities, efforts): the whole truck's
        loads are weighed while the load motion carries them."""
        if self.weigher is not None and self.target_kg is not None and not self.finished \
                and self.feedback.phase == LOAD and self._step == 'motion':
            self.weigher.add(t, q, qd, tau)

    def _weigh(self) -> str:
        """After the load motion: the load weighed (or, with too little motion, the mass the
        cut was fitted to) goes into the bed's estimate; a sentence for the log."""
        if self.weigher is None:
            return ''
        w = self.weigher.estimate()
        self.weigher.reset()
        if w is None:
            kg, text = self._want, (f'not weighed (too little motion in the load), '
                                    f'{self._want:.0f} kg counted (the fill wanted)')
        else:
            kg, text = w.mass_kg, f'weighed {w.text()}'
            if math.isfinite(self._predicted) and self._predicted > 0.0:
                self._takes.append(kg / self._predicted)
        self.result.weighed.append(kg)
        self._weighed_kg += kg
        self._dumps.append((self._spot[0], self._spot[1], float(kg)))
        return f'; the load {text}'

    def _fresh(self, m: Optional[MapState], now: float) -> bool:
        return m is not None and -0.5 <= now - m.stamp <= self.config.map_max_age

    def _next_entry(self, now: float):
        """The next cut's entry from the pile map (whole_truck.choose_entry), or None."""
        found = self._next_entries(now, 1)
        return found[0] if found else None

    def _next_entries(self, now: float, count: int) -> List[Any]:
        """Up to count candidate entries for the next cut (whole_truck.choose_entries)."""
        if not self._fresh(self._pile, now):
            return []
        avoid = self._cut_angles[-self.config.avoid_cuts:] if self.config.avoid_cuts else []
        return choose_entries(self._pile, zone=self.config.dig_zone, avoid=avoid, count=count)

    def _scout(self, now: float) -> bool:
        """Plan a dig from each of the best few entries (not executed) before the phase's motion
        goes to one (the approach or the return); False if there is nothing to choose between
        (one candidate, or scouting off): the entry stays the corridor's best."""
        cfg = self.config
        if cfg.scout_entries <= 1:
            return False
        found = self._next_entries(now, cfg.scout_entries)
        if len(found) < 2:
            return False
        self._scouts, self._scouted = found, []
        self._step = 'scout'
        self._deadline = now + cfg.motion_timeout
        self._say(f'choosing the next cut: planning a dig from each of {len(found)} entries')
        self._ask_scout()
        return True

    def _ask_scout(self) -> None:
        cfg = self.config
        e = self._scouts[len(self._scouted)]
        self._plan_pending = True
        self._out.append(Plan('scout', primitive=cfg.dig_primitive, bucket_empty=True,
                              timing=cfg.timing, fill_kg=cfg.fill_request_max
                              * cfg.full_bucket_kg, execute=False, use_start=True,
                              start=[float(v) for v in e.entry]))

    def _scouted_one(self, ok: bool, predicted: float, now: float) -> None:
        """A scout's answer: the next candidate, or the one predicted to fill most."""
        self._scouted.append(predicted if ok and math.isfinite(predicted) else 0.0)
        if len(self._scouted) < len(self._scouts) and now <= self._deadline:
            self._ask_scout()
            return
        self._end_scout(now)

    def _end_scout(self, now: float) -> None:
        got = self._scouted + [0.0] * (len(self._scouts) - len(self._scouted))
        best = int(np.argmax(got))
        self._entry = self._scouts[best]
        ranked = ', '.join(f'{kg:.0f} kg at {np.round(e.face_xy, 2).tolist()}'
                           for kg, e in zip(got, self._scouts))
        self._say(f'the next cut at {np.round(self._entry.face_xy, 2).tolist()} m: predicted '
                  f'fills {ranked}')
        self._scouts, self._scouted = [], []
        self._deadline = now + self.config.motion_timeout
        self._ask_plan('', now, scouted=True)

    def _begin_dig(self, now: float) -> None:
        """The pass's dig: from the entry where the arm stands, or first the approach to it."""
        cfg = self.config
        if not self._fresh(self._pile, now):
            age = 'none' if self._pile is None else f'{now - self._pile.stamp:.1f} s old'
            self._fail(ERROR_PERCEPTION, f'no fresh pile map on perception/pile_map ({age}; '
                       f'at most map_max_age {cfg.map_max_age:g} s): is the terrain node '
                       'running and the boom pair on?')
            return
        self._step = 'payload'
        self._deadline = now + cfg.service_timeout
        if not self._at_entry:
            self._entry = self._next_entry(now)
            if self._entry is None:
                self._fail(ERROR_PERCEPTION, 'the pile map shows no face within reach to dig '
                           '(no cell at least 0.6 m high on a ray 5 to 9 m from the swing '
                           'axis): is the pile empty or out of reach?')
                return
            e = self._entry
            self._enter(APPROACH, f'approach to the cut at {np.round(e.face_xy, 2).tolist()} m '
                        f'(the face {e.face_height:.2f} m high there, {e.corridor_kg:.0f} kg '
                        'in its corridor); payload_kg 0')
        else:
            self._enter(DIG, 'dig; payload_kg 0 (the bucket empty)')
        self._out.append(SetPayload(0.0))

    def payload_set(self, ok: bool, why: str, now: float) -> List[Any]:
        """control's answer to SetPayload (why: its reason when it refused)."""
        self._begin()
        if self.finished or self._step != 'payload':
            return self._out
        if not ok:
            return self._fail(ERROR_PLANNING, f'control refused payload_kg: {why}')
        self._t_motion = now
        self._deadline = now + self.config.motion_timeout
        if (self.feedback.phase == LOAD and not self._following and self.target_kg is None) \
                or self.feedback.phase == DIG:
            self._t_pass = now
        if self.feedback.phase == DIG:
            self._t_dig = now
        self._ask_plan(' again, to where the truck is now' if self._following else '', now)
        return self._out

    def _ask_plan(self, again: str, now: float, scouted: bool = False) -> None:
        """Ask plan_load for the phase's motion from where the arm stands (again: why, when it
        is asked again after a protective stop). A motion to the next cut's entry (the approach,
        the whole truck's return) first chooses it by scouting (scout_entries), unless
        `scouted` or asked again."""
        cfg = self.config
        phase = self.feedback.phase
        to_entry = phase == APPROACH or (phase == RETURN and self.target_kg is not None
                                         and self._return_to_entry)
        if to_entry and not scouted and not again and self._scout(now):
            return
        self._step = 'plan'
        self._plan_pending = True
        if phase == APPROACH:
            goal = [float(v) for v in self._entry.entry]
            self._say(f'planning the approach ({cfg.approach_primitive}) to '
                      f'{np.round(goal, 3).tolist()}{again}')
            self._out.append(Plan('approach', primitive=cfg.approach_primitive, use_goal=True,
                                  goal=goal, bucket_empty=True, timing=cfg.timing))
        elif phase == DIG:
            bed = self.feedback.bed_mass_kg
            self._want = fill_for_pass(bed, self.target_kg, cfg.full_bucket_kg)
            takes = self._takes[-cfg.take_memory:] if cfg.take_memory > 0 else []
            self._fill, why = fill_request(self._want, takes,
                                           cfg.fill_request_max * cfg.full_bucket_kg,
                                           cfg.take_prior)
            self._say(f'planning the dig ({cfg.dig_primitive}) to take {self._want:.0f} kg{why} '
                      f'(about {bed:.0f} of {self.target_kg:.0f} kg in the bed){again}')
            # No goal: the planner ends the dig where its demonstration ended, turned with the
            # entry about the swing axis (dig.py's TurnedDMP), and the load starts there.
            self._out.append(Plan('dig', primitive=cfg.dig_primitive, bucket_empty=True,
                                  timing=cfg.timing, fill_kg=self._fill))
        elif phase == LOAD:
            # The goal and side this pass saw go to the planner explicitly, so that the plan
            # does not depend on whether the planner's own subscription has the goal yet.
            side, goal, _ = self._used
            primitive = self.primitive or f'load_{side}'
            where = ''
            if self.target_kg is not None:
                bed = self._bed if self._fresh(self._bed, now) else None
                dx, dy, why = choose_dump_spot(bed, dumped=self._dumps,
                                               exclude=self._refused_spots)
                self._spot = (dx, dy)
                goal = dump_goal(goal, self._truck_yaw, dx, dy).tolist()
                where = f'; dump at {why}'
            self._say(f'planning the load ({primitive}){where}{again}')
            load = Plan('load', primitive=primitive, use_goal=True, goal=list(goal),
                        timing=cfg.timing)
            if self.target_kg is not None and cfg.check_return and self._dig_end is not None \
                    and not self._following:
                # First the way back from the spot, to where the load starts (the return's
                # fallback), not executed.
                self._check_load = load
                self._step = 'check'
                back = [float(v) for v in self._dig_end[:3]] + [cfg.return_pitch]
                self._out.append(Plan('check', primitive=f'return_{side}', use_goal=True,
                                      goal=back, bucket_empty=True, timing=cfg.timing,
                                      execute=False, use_start=True, start=list(goal)))
                return
            self._out.append(load)
        else:
            side = return_side(self.result.primitive, self._used[0])
            goal = [float(v) for v in self._home[:3]] + [self.config.return_pitch]
            if self.target_kg is not None and self._return_to_entry:
                # Back to the next cut's entry, chosen on the newest pile map (or by scouting).
                if not scouted:
                    self._entry = self._next_entry(now) or self._entry
                goal = [float(v) for v in self._entry.entry]
            self._say(f'planning the return (return_{side}){again}')
            scale = self.config.return_time_scale if self.config.timing == 'demonstration' \
                else 0.0
            self._out.append(Plan('return', primitive=f'return_{side}', use_goal=True, goal=goal,
                                  time_scale=scale, bucket_empty=True,
                                  timing=self.config.timing))

    def planned(self, ok: bool, message: str, primitive: str, goal: Sequence[float],
                stamp: Any, start: Sequence[float], duration: float, now: float,
                bound: float = math.nan, predicted_fill: float = math.nan) -> List[Any]:
        """plan_load's answer: the entry and goal used, the trajectory's stamp, its first point
        (x, y, z [m], q [rad]), duration [s] and duration_bound [s] (the limits' least time)."""
        self._begin()
        self._plan_pending = False
        if self.finished:
            return self._out
        if self._step == 'stop':  # canceled meanwhile: a plan that started must stop too
            if ok:
                self._stop_answer = None
                self._out.append(Stop())
            elif self._stop_answer is not None:
                self._end_stop()
            return self._out
        if self._step == 'scout':
            self._scouted_one(ok, predicted_fill, now)
            return self._out
        if self._step == 'check':
            self._checked(ok, message, now)
            return self._out
        if self._step != 'plan':
            return self._out
        label = self._label()
        if not ok and label == 'load' and self.target_kg is not None \
                and (TRUCK_REFUSAL in message or any(r in message for r in REACH_REFUSALS)) \
                and not math.isfinite(self._protected_until) \
                and self._another_spot(message, now):
            return self._out
        if not ok and label == 'return' and self.target_kg is not None \
                and self._return_to_entry and TRUCK_REFUSAL in message \
                and not math.isfinite(self._protected_until):
            # Refused for the truck itself (it does not walk away): back at once.
            return self._return_home(message, now)
        if not ok and any(w in message for w in WAIT_REFUSALS) \
                and not math.isfinite(self._protected_until) and self.config.obstacle_wait > 0.0:
            # Refused for what stands in the way (a person may walk on), or by a planner that
            # has just started: wait and ask again.
            self._protected_until = now + self.config.obstacle_wait
            self._deadline = self._protected_until
            self._waiting = f'plan_load ({label}) refused it for {self.config.obstacle_wait:g} s'
        if not ok:
            self._refusal = message
        resumed = math.isfinite(self._protected_until)
        if not ok and resumed and now < self._protected_until:
            # After a protective stop the way may still be blocked: ask again in a while.
            self._step = 'protected'
            self._retry_at = now + self.config.replan_interval
            self._say(f'the {label} after the protective stop cannot be planned yet: {message};'
                      f' asking again in {self.config.replan_interval:g} s')
            return self._out
        if not ok and label == 'return' and self.target_kg is not None \
                and self._return_to_entry:
            return self._return_home(message, now)
        if not ok:
            return self._fail(ERROR_PLANNING, f'plan_load ({label}): {message}')
        if resumed:
            self._protected_until = self._retry_at = math.inf
            self._deadline = now + self.config.motion_timeout
            self._refusal = self._waiting = ''
        self._following = False
        if label == 'load' and self._home is None:   # the pass's first load plan
            self.result.primitive = primitive
            self.result.goal = [float(v) for v in goal]
            self._home = [float(v) for v in start]
        if label == 'dig':
            self._predicted = float(predicted_fill)
            self._dig_end = [float(v) for v in goal]
        self._plan_stamp = stamp
        self._plan_at = now
        self._duration = float(duration)
        self._bounds[label] = float(bound)
        self.feedback.progress = 0.0
        self._step = 'motion'
        self._heard = now
        self._executed = False
        self._say(f'{label}: {message}')
        if self._status is not None:
            self._check_motion(now)
        return self._out

    def _return_home(self, message: str, now: float) -> List[Any]:
        """A return straight to the next entry refused (an entry near the machine can leave the
        reach; from a dump spot near the truck's cab, the path can cross it): back to where the
        load started (reached before), and the approach to the entry next pass."""
        self._return_to_entry = False
        self._say(f"the return to the next cut's entry cannot be planned ({message}); "
                  'back to where the load started, then the approach')
        self._ask_plan(' to where the load started', now)
        return self._out

    def _checked(self, ok: bool, message: str, now: float) -> None:
        """The way back from the dump spot: refused for the truck, another spot (if one is
        left); otherwise the load to this spot."""
        load, self._check_load = self._check_load, None
        if not ok and TRUCK_REFUSAL in message \
                and self._another_spot(message, now, 'the way back from'):
            return
        self._step = 'plan'
        self._plan_pending = True
        self._deadline = now + self.config.motion_timeout
        if load is not None:
            self._out.append(load)

    def _another_spot(self, message: str, now: float, what: str = 'the load to') -> bool:
        """The whole truck's load refused for the truck itself at this pass's dump spot (its
        path from the dig's end crosses a wall or the cab), or for the reach (the spot's goal
        or the path to it out of reach): the next best spot, if one is left (False: none; the
        refusal is handled as any other). `what` names the motion refused (the way back from a
        spot, when it is checked before the load)."""
        self._refused_spots.append(self._spot)
        if len(self._refused_spots) >= DUMP_SPOTS:
            return False
        dx, dy = self._spot
        why = 'clear of the truck' if TRUCK_REFUSAL in message else 'within the reach'
        self._say(f'{what} the spot at {dx:+.1f}, {dy:+.1f} m cannot be planned {why} '
                  f'({message}); another spot')
        self._ask_plan(' to another spot', now)
        return True

    def control(self, state: str, stamp: Any, message: str, tracking_error: Sequence[float],
                progress: float, tracking_rms: float, tracking_max: float,
                now: float, at: Optional[float] = None) -> List[Any]:
        """control/status: its state (the supervisor's name of the ControlStatus constant), the
        trajectory stamp it is about, and its figures; `at` [s]: the status's own stamp (sim
        time). A status stamped before the plan was answered, or ahead of now (an older time
        base), is not about this plan, even with its trajectory stamp: after a simulator reset
        the same plan comes with the same stamp, and a control that aborted the last one says
        so with it."""
        self._begin()
        self._heard = now   # (not max: a reset of the sim starts sim time again)
        err = np.asarray(tracking_error, dtype=float)
        self._status = dict(state=state, stamp=stamp, message=message, error=err,
                            progress=progress, rms=tracking_rms, max=tracking_max, at=at)
        fb = self.feedback
        fb.tracking_error = float(np.linalg.norm(err[:3]))
        fb.pitch_error = float(err[3])
        if self._step == 'motion' and stamp == self._plan_stamp:
            fb.progress = float(progress)
        if not self.finished and self._step == 'motion':
            self._check_motion(now)
        elif not self.finished and self._step == 'goal' and self._control_wait:
            self._check_goal(now)
        elif not self.finished and self._step == 'protected' and state == STOPPED_STATE \
                and not math.isfinite(self._retry_at):
            self._ask_plan(' again, from where the protective stop left the arm', now)
        return self._out

    def _check_motion(self, now: float) -> None:
        st = self._status
        label = self._label()
        at = st.get('at')
        if at is not None and not (self._plan_at - 1e-6 <= at <= now + 0.5):
            return    # from before the plan was answered (or another time base): not about it
        if st['stamp'] != self._plan_stamp:
            if self._executed and not st['stamp'] and st['state'] in ('idle', 'holding'):
                # About no plan at all, after it had ours: a control that started again.
                self._fail(ERROR_CONTROL, f'control failed: it lost the {label} plan (it says '
                           f'{st["state"]}: {st["message"]}): the control process restarted; '
                           'the plan is not sent again')
            return
        if st['state'] == EXECUTING:
            self._executed = True
            return
        if st['state'] == PROTECTIVE:
            self.protective_stops += 1
            self._step = 'protected'
            self._waiting = ('it was stopped by the protective field and could not go on within '
                             f'{self.config.protective_timeout:g} s of sim time')
            self._protected_until = now + self.config.protective_timeout
            self._deadline = self._protected_until
            self._say(f'{label} stopped by the protective field ({st["message"]}); waiting for '
                      'the field to clear, then planning it again from where the arm stands')
            return
        if st['state'] != DONE_STATE:
            self._fail(ERROR_CONTROL, f'control did not finish the {label} ({st["state"]}): '
                       f'{st["message"]}')
            return
        self._motions.append((self._duration, st['rms'], st['max']))
        self.feedback.progress = 1.0
        r = self.result
        if label == 'approach':
            self._at_entry = True
            self._t_motion = now
            self._deadline = now + self.config.motion_timeout
            self._enter(DIG, f'at the entry (control: {st["message"]}); dig')
            self._t_pass = self._t_dig = now
            self._ask_plan('', now)
            return
        if label == 'dig':
            self._at_entry = False
            if self._entry is not None:
                self._cut_angles.append(self._entry.angle)
            r.dig_times.append(now - self._t_dig)
            r.dig_fills.append(self._fill)
            r.dig_predicted.append(self._predicted)
            self._step = 'payload'
            self._deadline = now + self.config.service_timeout
            self._enter(LOAD, f'dig done in {now - self._t_dig:.2f} s of sim time (control: '
                        f'{st["message"]}); payload_kg {self.config.full_bucket_kg:g} kg')
            self._out.append(SetPayload(self.config.full_bucket_kg))
            return
        if label == 'load':
            r.load_times.append(now - self._t_pass)
            r.final_error = float(np.linalg.norm(st['error'][:3]))
            self._step = 'dwell'
            self._deadline = now + self.config.dump_dwell
            weighed = self._weigh() if self.target_kg is not None else ''
            self._enter(DUMP, f'load done in {now - self._t_pass:.2f} s of sim time (control: '
                        f'{st["message"]}){weighed}; dumping for {self.config.dump_dwell:g} s')
            return
        r.cycle_times.append(now - self._t_pass)
        r.cycle_bounds.append(self._bounds.get('load', math.nan) + self.config.dump_dwell
                              + self._bounds.get('return', math.nan))
        r.passes += 1
        fb = self.feedback
        if self.target_kg is not None:
            self._at_entry = self._return_to_entry   # the return went to the next entry
            r.bed_masses.append(self.perceived_kg)
            self._pass_done_whole(now, st['message'])
            return
        self._enter(PASS_DONE, f'pass {fb.pass_number} of {fb.passes_goal} done in '
                    f'{now - self._t_pass:.2f} s of sim time (return, control: {st["message"]}); '
                    f'about {fb.bed_mass_kg:g} kg in the bed (estimate)')
        if r.passes >= fb.passes_goal:
            self._finish(True, ERROR_NONE, f'{plural(r.passes)} done, about {fb.bed_mass_kg:g} kg '
                         'in the bed (the estimate: full_bucket_kg a pass); cycle '
                         + ', '.join(f'{c:.2f}' for c in r.cycle_times) + ' s of sim time')
        else:
            self._next_pass(now)

    def _pass_done_whole(self, now: float, control: str) -> None:
        """The whole truck after a pass: full (the weighed or perceived load), out of passes,
        or on."""
        cfg, fb, r = self.config, self.feedback, self.result
        bed = fb.bed_mass_kg
        how = 'weighed' if self.weigher is not None else 'perceived'
        seen = f'; perception/bed_map: {self.perceived_kg:.0f} kg' \
            if self.weigher is not None and math.isfinite(self.perceived_kg) else ''
        self._enter(PASS_DONE, f'pass {fb.pass_number} done in {now - self._t_pass:.2f} s of '
                    f'sim time (return, control: {control}); {bed:.0f} of {self.target_kg:.0f} '
                    f'kg in the bed ({how}{seen})')
        cycles = ', '.join(f'{c:.1f}' for c in r.cycle_times)
        if truck_full(bed, self.target_kg, cfg.full_bucket_kg, cfg.fill_tolerance):
            self._finish(True, ERROR_NONE, f'the truck is full: {bed:.0f} kg in the bed '
                         f'({how}; target {self.target_kg:.0f} kg) after '
                         f'{plural(r.passes)}; cycles {cycles} s of sim time')
        elif r.passes >= fb.passes_goal:
            self._finish(False, ERROR_PLANNING, f'{plural(r.passes)} done (the most for '
                         f'{self.target_kg:.0f} kg), but only {bed:.0f} kg in the bed '
                         f'({how})')
        else:
            self._next_pass(now)

    def _dumped(self, now: float) -> None:
        if self.target_kg is None:
            self.feedback.bed_mass_kg += self.config.full_bucket_kg
        elif self.weigher is not None:
            self.feedback.bed_mass_kg = self._weighed_kg
        self._step = 'payload'
        self._deadline = now + self.config.service_timeout
        self._enter(RETURN, f'dumped (about {self.feedback.bed_mass_kg:.0f} kg in the bed); '
                    'payload_kg 0')
        self._out.append(SetPayload(0.0))

    # --- cancel -------------------------------------------------------------------------------
    def cancel(self, now: float) -> List[Any]:
        """The client canceled: stop the arm (control/stop), whatever the phase."""
        self._begin()
        if self.finished or self._step == 'stop':
            return self._out
        self._why = ''
        self._stop(now, after=ERROR_CANCELED)
        return self._out

    def _stop(self, now: float, after: int) -> None:
        self._after_stop = after
        self._stop_time = now
        self._stop_answer = None
        self._step = 'stop'
        self._deadline = now + self.config.service_timeout
        self._phase_before_stop = self.feedback.phase
        self._enter(STOPPING, 'stopping the arm (control/stop): it comes to rest, then the '
                    'brakes hold')
        self._out.append(Stop())

    def stopped(self, ok: bool, message: str, now: float) -> List[Any]:
        """control/stop's answer. The goal ends unless a plan_load call is still out (whose
        plan, if it starts, is stopped as well)."""
        self._begin()
        if self.finished or self._step != 'stop':
            return self._out
        if not ok:
            return self._finish(False, self._after_stop, f'the stop failed: {message}; use the '
                                'emergency stop (control/emergency_stop)')
        self._stop_answer = message
        if self._plan_pending:
            return self._out  # planned() asks for another stop if that plan started
        self._end_stop()
        return self._out

    def _end_stop(self) -> None:
        if self._after_stop == FOLLOW:
            # The truck moved: wait for its new goal to be steady, then load there.
            self._following = True
            self._used = None
            # The arm comes to rest within about 0.85 s of the stop (docs/SAFETY.md): the goal
            # used is stamped stop_settle + goal_settle after it, and the plan starts from rest.
            self._asked = self._stop_time + self.config.stop_settle
            self._step = 'goal'
            self._deadline = self._stop_time + self.config.goal_timeout
            self._enter(LOAD, f'{self._why}; the arm stopped ({self._stop_answer}); waiting '
                        'for a steady dump goal on truck/load_goal')
            return
        if self._after_stop == ERROR_CANCELED:
            self._finish(False, ERROR_CANCELED, f'canceled in pass {self.feedback.pass_number} '
                         f'({PHASES[self._phase_before_stop]}): {self._stop_answer}; '
                         f'{plural(self.result.passes)} done')
        else:
            self._fail(self._after_stop, self._why)
