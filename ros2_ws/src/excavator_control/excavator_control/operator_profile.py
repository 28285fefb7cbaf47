"""A scripted operator: a deterministic stand-in for a person loading a truck (no rclpy).

It sends what a person with a task-space teleop interface would send: pivot rates x, y, z
[m/s] and the bucket pitch rate q [rad/s] (TeleopCommand mode 'task'), looking at where the
bucket is (the FK of the measured joints), in the order an operator works:

1. wait: a reaction time at rest after the start (0.3 to 0.5 s);
2. lift: raise the pivot from the dig pose (about (7.0, 0, 2.95) m, q 3.1 rad, bucket full) to
   the carry height (4.7 to 4.8 m), rolling the bucket out a little (q to 2.65 to 2.75 rad:
   with q kept at 3.1 the bucket joint would reach its limit as the boom rises; the load stays
   in);
3. lift and swing: after 5 to 10 % of the lift, the swing to the carry point above the bed
   begins while the lift goes on: the bed's centre pulled in towards the machine by 0.55 to
   0.75 m, so that the bucket's cavity (out from the pivot at the dump pitch) ends over the
   centre, and up to 10 cm off to either side. The path lies between the arc about the swing
   axis and the straight line (the person cuts the corner by 40 to 70 %). The lift is done in
   about 2 s, before the bucket is near the bed: the bucket, which hangs up to 1.8 m below the
   pivot, clears the walls' tops (2.5 m) and the cab;
4. swing and dump: from 45 to 55 % of the swing (the turret slowing down towards the bed, the
   lift done) the person opens the bucket, to q 0.75 to 0.85 rad, while the swing goes on: the
   load starts to leave the bucket (below about q 2.0 rad) with the pivot over the bed, within
   about 1.4 m of the carry point along the swing, which runs along the bed's length (in this
   simulator about half the load stays in at 1.2 rad, and all of it leaves below 0.85 rad);
5. dump: the swing done, the bucket goes on opening to its angle, the pivot held;
6. done: zero rates; the caller goes on sending zeros for a moment and stops.

The whole motion takes about 5.5 s (a quick operator: the Caterpillar Performance Handbook gives
10 to 17 s for a whole cycle, digging included).

How a person moves (the human part). Each move has a speed profile with smooth raised-cosine
rises and falls (the swing's is a bell close to the minimum-jerk profile of human reaching,
Flash and Hogan 1985; the lift pushes off more briskly), whose progress runs at an uneven pace:
two slow sinusoids (5 to 8 % at 0.15 to 0.3 Hz, 2 to 4 % at 0.4 to 0.6 Hz) and a hesitation in
the lift and in the dump (a smooth dip of 25 to 50 % for 0.25 to 0.7 s). The swing wavers off
its path by a few cm (sums of slow sinusoids, 0.08 to 0.3 Hz, vanishing at both ends) and the
rates carry a tremor of 0.5 % of the speed (1.5 to 3 Hz). The pace only stretches time, so
each move still ends where it was aimed, smoothly; the person also steers the bucket back
towards where the hand meant it to be (0.8 /s), which is what keeps it on its way when the
machine lags. The dump eases into its angle (a first-order finish, 0.15 s). Every draw comes
from one seeded generator at construction (numpy default_rng(seed)): a seed gives the same
operator every time. Times are sim time [s] from the operator's start; nothing here reads a
wall clock.

Tuned for learning (the operator is the stand-in for a person, so it, not the planner, was
tuned): the joint speeds stay under 90 % of the limits (swing 1.187, boom 0.70, stick 0.90,
bucket 1.40 rad/s) and the swing's acceleration within the 0.6 rad/s^2 of DEMO_TELEOP, so
that a DMP
learned from the demonstration replays it without being slowed down (the planner keeps joint
speeds under 95 % of the limits and the rigid-body efforts under 90 %). A DMP reproduces
a demonstration like a blur over a share of its duration (the error grows with the
accelerations), so the moves overlap and fill the demonstration and none of them is abrupt.
The last move of a demonstration decides how the learned primitive ends (its last kernels see
the demonstration's last fraction of a second and then rest), so the dump eases into its angle
with a time constant near the primitive's own damping time tau / D (D = 2 sqrt(K) = 40 with the
planner's K = 400; tau is about 5.5 s): the primitive then stops near its goal instead of
running on past it, as it did after an abrupt stop.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional, Sequence

import numpy as np

# The simulator's default truck poses (truck frame origin under the bed's centre) [m].
TRUCK_XY = {'left': (1.0, 6.0), 'right': (1.0, -6.0)}
PHASES = ('wait', 'lift', 'lift_and_swing', 'swing_and_dump', 'dump', 'done')
RETURN_PHASES = ('wait', 'swing_back', 'swing_and_lower', 'done')
TASKS = ('load', 'return')
# Control's teleop limits the scripted operator is recorded with (scripts/make_demo_bags.sh
# passes them to start_control.sh): an expert's, beyond control's defaults for people (swing
# 0.3 rad/s^2, bucket 3, 3 m/s): the swing up to the 0.6 rad/s^2 that 80 kN m give a full
# bucket's turret pulled in (the operator's swing keeps below the 0.42 of full reach while it is
# there), the bucket's up to 6 (90 kN m on about 4000 kg m^2 would give 20).
DEMO_TELEOP = {'accel_limit': [0.6, 1.0, 1.5, 6.0], 'task_speed_limit': 4.0}
# Where the return goes: the dig pose the simulator starts in [m], with the bucket opened for
# the next cut (the load starts there at q 3.1 rad, curled round a full bucket).
DIG_XYZ = (7.0, 0.0, 2.95)
# Nominal speeds and times (each drawn within +-10 % or +-5 %).
LIFT_SPEED = 1.4      # [m/s] peak of the lift
TRAVEL_TIME = 4.2     # [s] of the swing (80 degrees: it peaks at about 0.7 rad/s)
DUMP_RATE = 1.1       # [rad/s] of the bucket opening
STEER = 0.8           # [1/s] how hard the person steers the bucket back to where it was meant
ARRIVED = 0.05        # [m] close enough to the aim: the person lets go
SETTLE_MAX = 1.5      # [s] ... or lets go after this long trying
TREMOR = 0.005        # [-] tremor of the rates, of the speed


@dataclass
class OperatorCommand:
    """What the operator sends now."""

    mode: str                 # 'task'
    velocity: np.ndarray      # x, y, z [m/s], q [rad/s]
    phase: str
    done: bool


def _hann_ramp(x: float) -> float:
    """0 at x <= 0, 1 at x >= 1, a raised cosine between."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    return 0.5 - 0.5 * math.cos(math.pi * x)


class Shape:
    """A speed profile over progress u in [0, 1]: a raised-cosine rise over the share `rise`,
    a cruise, a raised-cosine fall over the share `fall`; its mean over u is 1.

    rise = fall = 0.5 is a bell close to the minimum-jerk profile of human reaching (Flash and
    Hogan 1985); a short rise is a lever pushed briskly from rest.
    """

    def __init__(self, rise: float, fall: float):
        if not (0.0 < rise <= 0.5 and 0.0 < fall <= 0.5):
            raise ValueError(f'rise and fall must be in (0, 0.5], got {rise}, {fall}')
        self.rise, self.fall = rise, fall
        self.peak = 1.0 / (1.0 - 0.5 * rise - 0.5 * fall)  # the speed's peak over its mean

    def rate(self, u: float) -> float:
        """d position share / du at u."""
        return self.peak * _hann_ramp(u / self.rise) * _hann_ramp((1.0 - u) / self.fall)


class SwingShape:
    """The speed profile of a swing with the lever held over: the turret accelerates at about
    the swing motor's relief torque, then brakes the same way (a person feels how hard the
    turret pulls and holds the lever there), with smooth changes of the acceleration over the
    share `jerk` of the move at its start, at the switch and at its end.

    accel_share: the share of the move spent accelerating (a1 / a2 = (1 - share) / share for
    the accelerations a1, then a2: a full bucket accelerates slowly at full reach and brakes
    harder pulled in; an empty one the other way round). rate(u) and peak as Shape's. Its peak
    acceleration is about 4.5 displacement / duration^2 against the bell's 2 pi, so for the
    same acceleration a swing takes about 15 % less time.
    """

    def __init__(self, accel_share: float, jerk: float = 0.08, samples: int = 4001):
        if not (0.2 <= accel_share <= 0.8 and 0.0 < jerk < 0.2):
            raise ValueError(f'accel_share must be in [0.2, 0.8] and jerk in (0, 0.2), got '
                             f'{accel_share}, {jerk}')
        u = np.linspace(0.0, 1.0, samples)
        ramp = np.vectorize(_hann_ramp)
        acc = np.where(u < accel_share,
                       ramp(u / jerk) * ramp((accel_share - u) / jerk),
                       -ramp((u - accel_share) / jerk) * ramp((1.0 - u) / jerk))
        du = u[1] - u[0]
        pos_area = acc[acc > 0].sum()
        acc[acc < 0] *= pos_area / -acc[acc < 0].sum()   # at rest again at the end
        vel = np.concatenate([[0.0], np.cumsum(0.5 * (acc[1:] + acc[:-1])) * du])
        vel = np.maximum(vel, 0.0)
        vel /= np.trapezoid(vel, u)                        # its mean over u is 1
        self.u, self.vel = u, vel
        self.peak = float(vel.max())
        self.peak_accel = float(np.abs(np.gradient(vel, u)).max())   # x displacement / T^2

    def rate(self, u: float) -> float:
        """d position share / du at u."""
        return float(np.interp(u, self.u, self.vel))


BELL = Shape(0.5, 0.5)
# The load's swing accelerates a full bucket at full reach (80 kN m give its turret about
# 0.42 rad/s^2) and brakes it pulled in (0.63): 60 % of it accelerating. The return's
# accelerates an empty bucket pulled in (0.87) and brakes it at full reach (0.62): 42 %.
LOAD_SWING = SwingShape(0.5)
RETURN_SWING = SwingShape(0.42)
# The lift starts briskly from rest (a lever pushed, about 0.4 s to speed); the swing is the
# lever held over (SwingShape); the bucket opens fairly briskly and stops softly.
LIFT_SHAPE = Shape(0.15, 0.5)
DUMP_RISE = 0.4       # [s] the bucket's opening speeds up over this
DUMP_TC = 0.15        # [s] time constant of its first-order finish (about tau / D, see above)
DUMP_TOL = 0.003      # [rad] close enough to the dump angle: the person lets go


def _dip(t: float, start: float, width: float, depth: float) -> float:
    """1 outside [start, start + width]; a smooth dip to 1 - depth inside."""
    if not start <= t <= start + width:
        return 1.0
    return 1.0 - depth * math.sin(math.pi * (t - start) / width) ** 2


class Move:
    """One move of a displacement [m or rad] with a Shape, over `duration` [s] at even pace.

    step(t, dt, pace) advances the progress u by pace dt / duration and returns the rate (a
    vector like the displacement): displacement x shape.rate(u) x pace / duration, so that the
    move ends at its displacement whatever the pace was. The hesitation (at progress `at`, a
    dip of `depth` for `width` seconds) is part of the pace.
    """

    def __init__(self, displacement: Sequence[float], peak_speed: float, shape: Shape = BELL,
                 hesitation: Optional[Sequence[float]] = None, shortest: float = 0.4):
        self.displacement = np.asarray(displacement, dtype=float)
        self.shape = shape
        size = float(np.linalg.norm(self.displacement))
        self.duration = max(shape.peak * size / peak_speed, shortest)
        self.hesitation = tuple(hesitation) if hesitation is not None else (2.0, 0.1, 0.0)
        self.hesitation_start = math.nan
        self.u = 0.0

    @property
    def done(self) -> bool:
        return self.u >= 1.0

    def step(self, t: float, dt: float, pace: float) -> np.ndarray:
        if self.done:
            return np.zeros_like(self.displacement)
        at, width, depth = self.hesitation
        if math.isnan(self.hesitation_start) and self.u >= at:
            self.hesitation_start = t
        m = pace * _dip(t, self.hesitation_start, width, depth)
        rate = self.shape.rate(self.u) * m / self.duration
        self.u = min(self.u + m * dt / self.duration, 1.0)
        return self.displacement * rate


class Approach:
    """A move that eases into its target: a raised-cosine rise over `rise` [s] to `speed`
    [unit/s] (times the pace, with a hesitation at the share `at` of the way), then a
    first-order finish with time constant `tc` [s] (the rate is remaining / tc once that is the
    smaller), done within `tol` of the target.

    The first-order finish is how a person eases a bucket to its angle; it also ends a
    demonstration about the way a DMP ends (a critically damped spring whose velocity decays
    with about tau / D at the end), so that the learned primitive stops at its goal instead of
    running on past it.
    """

    def __init__(self, distance: float, speed: float, rise: float, tc: float, tol: float,
                 hesitation: Optional[Sequence[float]] = None):
        self.distance = float(distance)
        self.speed, self.rise, self.tc, self.tol = float(speed), float(rise), float(tc), tol
        self.hesitation = tuple(hesitation) if hesitation is not None else (2.0, 0.1, 0.0)
        self.hesitation_start = math.nan
        self.start = math.nan
        self.done = False

    def step(self, t: float, remaining: float, pace: float) -> float:
        """The rate [unit/s] at time t [s] with `remaining` [unit] still to go (signed)."""
        if self.done:
            return 0.0
        if math.isnan(self.start):
            self.start = t
        if abs(remaining) <= self.tol:
            self.done = True
            return 0.0
        at, width, depth = self.hesitation
        if math.isnan(self.hesitation_start) and \
                1.0 - abs(remaining) / max(abs(self.distance), 1e-9) >= at:
            self.hesitation_start = t
        m = pace * _dip(t, self.hesitation_start, width, depth)
        rate = min(self.speed * _hann_ramp((t - self.start) / self.rise) * m,
                   abs(remaining) / self.tc)
        return math.copysign(rate, remaining)


class OperatorProfile:
    """The scripted operator's decisions; call command(t, pose) once per measurement.

    side: 'left' or 'right' (the truck at the simulator's default pose for that side, unless
    truck_xy [m] is given); seed: the seed of every random choice. t [s] must increase.
    """

    def __init__(self, side: str = 'left', seed: int = 0,
                 truck_xy: Optional[Sequence[float]] = None, task: str = 'load'):
        if side not in TRUCK_XY:
            raise ValueError(f"side must be 'left' or 'right', got {side!r}")
        if task not in TASKS:
            raise ValueError(f"task must be 'load' or 'return', got {task!r}")
        self.side = side
        self.task = task
        self.seed = int(seed)
        rng = np.random.default_rng(self.seed)
        u = rng.uniform
        bed = np.asarray(truck_xy if truck_xy is not None else TRUCK_XY[side], dtype=float)
        radial = bed / np.linalg.norm(bed)
        self.lateral = np.array([-radial[1], radial[0]])
        # Where the pivot should stop, with a person's imprecision of up to 10 cm either way.
        self.carry_xy = bed - radial * u(0.55, 0.75) + self.lateral * u(-0.1, 0.1)
        self.carry_z = 4.75 + u(-0.05, 0.05)           # [m]
        self.carry_q = u(2.65, 2.75)                   # [rad] the bucket rolled a little to lift
        self.dump_q = u(0.75, 0.85)                    # [rad] (at 1.2 half the load stays in)
        self.reaction = u(0.3, 0.5)                    # [s] at rest before the lift
        self.swing_after = u(0.05, 0.1)                # [-] share of the lift before the swing
        self.swing_delay = u(0.05, 0.15)               # [s] reaction to that
        self.dump_at = u(0.3, 0.4)                     # [-] share of the swing: open the bucket
        self.lift_speed = LIFT_SPEED * u(0.9, 1.1)
        self.travel_time = TRAVEL_TIME * u(0.95, 1.05)  # [s] of the swing to the carry point
        self.cut = u(0.1, 0.3)                         # [-] 0: an arc, 1: the straight line
        self.dump_rate = DUMP_RATE * u(0.9, 1.1)
        # The pace wavers slowly (the swing's inertia allows little more).
        self.modulation = (u(0.05, 0.08), u(0.15, 0.3), u(0.0, 2 * math.pi),
                           u(0.02, 0.04), u(0.4, 0.6), u(0.0, 2 * math.pi))
        # Hesitations: (at progress, width [s], depth). None in the swing: with a full bucket
        # the turret cannot slow down and speed up again that quickly (a person feels that).
        self.hesitations = {'lift': (u(0.5, 0.7), u(0.5, 0.7), u(0.25, 0.4)),
                            'travel': None,
                            'dump': (u(0.3, 0.5), u(0.25, 0.4), u(0.3, 0.5))}
        # Noise as sums of sinusoids with drawn frequencies and phases: smooth (a person's hand
        # has inertia), so it can be differentiated into rates. Rows: the waver across the line,
        # along it and in z (0.08 to 0.3 Hz), and the tremor of x, y, z and q (1.5 to 3 Hz).
        self.waver = u(0.03, 0.06)                     # [m] amplitude of the path's waver
        self.tremor = TREMOR                           # [-] of the speed
        freqs = np.concatenate([u(0.08, 0.3, (3, 3)), u(1.5, 3.0, (4, 3))])
        self.noise_terms = (freqs, u(0.0, 2 * math.pi, freqs.shape))
        # The return (task 'return'): back to the dig pose, within a person's 5 cm.
        self.dig_xy = np.array(DIG_XYZ[:2]) + u(-0.05, 0.05, 2)
        self.dig_z = DIG_XYZ[2] + u(-0.03, 0.03)       # [m]
        self.dig_q = u(2.1, 2.3)                       # [rad] the bucket opened for the next cut
        self.close_time = u(2.6, 3.0)                  # [s] the bucket closes over this
        self.lower_at = u(0.4, 0.5)                    # [-] share of the swing: start lowering
        self.lower_speed = 1.3 * LIFT_SPEED * u(0.9, 1.1)
        self.path_end = self.carry_xy if task == 'load' else self.dig_xy
        self.close: Optional[Move] = None
        self.lower: Optional[Move] = None
        # State.
        self.phase = 'wait'
        self.phase_start = 0.0
        self.intended: Optional[np.ndarray] = None  # where the person means the bucket to be
        self.aim = np.zeros(4)               # where the person wants it in the end [m, rad]
        self.lift: Optional[Move] = None
        self.travel: Optional[Move] = None
        self.travel_start = math.nan
        self.path_start = np.zeros(2)
        self.path_share = 0.0
        self.dump: Optional[Approach] = None
        self.settle_start = math.nan
        self.last_t: Optional[float] = None
        self.last_offset = np.zeros(3)
        self.done_time = math.nan

    # --- helpers -----------------------------------------------------------------------------
    def pace(self, t: float) -> float:
        a1, f1, p1, a2, f2, p2 = self.modulation
        return 1.0 + a1 * math.sin(2 * math.pi * f1 * t + p1) \
            + a2 * math.sin(2 * math.pi * f2 * t + p2)

    def _noise(self, t: float) -> np.ndarray:
        """Seven smooth noise signals of about unit amplitude at time t [s]."""
        freqs, phases = self.noise_terms
        return np.sin(2 * math.pi * freqs * t + phases).sum(axis=1) / math.sqrt(1.5)

    def _arrived(self, t: float, pose: np.ndarray) -> bool:
        """The person lets go once the bucket is where they aimed (within ARRIVED [m]), still
        steering it there until then (the machine lags the hand), or after SETTLE_MAX [s]."""
        if math.isnan(self.settle_start):
            self.settle_start = t
        near = float(np.linalg.norm(self.aim[:3] - pose[:3])) <= ARRIVED
        return near or t - self.settle_start >= SETTLE_MAX

    def _enter(self, phase: str, t: float) -> None:
        self.phase = phase
        self.phase_start = t

    def _offset(self, t: float) -> np.ndarray:
        """The travel's waver off its line [m] (x, y, z); zero before, after and at its ends."""
        if self.travel is None or self.travel.done:
            return np.zeros(3)
        envelope = math.sin(math.pi * self.travel.u) ** 2
        n = self._noise(t)
        x, y = self.intended[:2]
        radial = np.array([x, y]) / max(math.hypot(x, y), 1e-9)
        tangential = np.array([-radial[1], radial[0]])
        xy = self.waver * (radial * n[0] + 0.5 * tangential * n[1])
        return envelope * np.array([xy[0], xy[1], 0.3 * self.waver * n[2]])

    def _start_travel(self) -> None:
        """The swing to the carry point: a path between the arc about the swing axis and the
        straight line (a person cuts the corner by the share `cut`), in travel_time."""
        self.path_start = self.intended[:2].copy()
        self.path_share = 0.0
        shape = LOAD_SWING if self.task == 'load' else RETURN_SWING
        self.travel = Move([1.0], 1.0, shape, self.hesitations['travel'])
        self.travel.duration = self.travel_time
        self.aim[:2] = self.path_end

    def _path_tangent(self, w: float) -> np.ndarray:
        """d position / d (path share) [m] of the travel's path at the share w in [0, 1]."""
        p0, p1 = self.path_start, self.path_end
        r0, a0 = math.hypot(*p0), math.atan2(p0[1], p0[0])
        r1, a1 = math.hypot(*p1), math.atan2(p1[1], p1[0])
        da = math.remainder(a1 - a0, 2 * math.pi)
        r, a = r0 + (r1 - r0) * w, a0 + da * w
        arc = (r1 - r0) * np.array([math.cos(a), math.sin(a)]) \
            + r * da * np.array([-math.sin(a), math.cos(a)])
        return (1.0 - self.cut) * arc + self.cut * (p1 - p0)

    # --- the decisions -----------------------------------------------------------------------
    def _return(self, t: float, dt: float, pace: float, pose: np.ndarray) -> np.ndarray:
        """The return's hand rates: swing back to the dig pose, closing the bucket to dig_q
        from the start, lowering to dig_z from the share lower_at of the swing (the bucket
        stays over the walls' height until it is clear of the truck)."""
        v = np.zeros(4)
        if self.phase == 'wait' and t >= self.reaction:
            self._enter('swing_back', t)
            self.travel_start = t
            self._start_travel()
            self.close = Move([0.0, 0.0, 0.0, self.dig_q - pose[3]], 1.0, BELL)
            self.close.duration = self.close_time
            self.aim[3] = self.dig_q
        if self.phase in ('swing_back', 'swing_and_lower'):
            rate = self.travel.step(t, dt, pace)[0]
            v[:2] += rate * self._path_tangent(self.path_share + 0.5 * rate * dt)
            self.path_share = min(self.path_share + rate * dt, 1.0)
            v += self.close.step(t, dt, pace)
            if self.phase == 'swing_back' and self.travel.u >= self.lower_at:
                self._enter('swing_and_lower', t)
                self.lower = Move([0.0, 0.0, self.dig_z - pose[2], 0.0], self.lower_speed,
                                  BELL)
                self.aim[2] = self.dig_z
            if self.lower is not None:
                v += self.lower.step(t, dt, pace)
                if self.travel.done and self.close.done and self.lower.done and \
                        self._arrived(t, pose):
                    self._enter('done', t)
                    self.done_time = t
        return v

    def command(self, t: float, pose: Sequence[float]) -> OperatorCommand:
        """Rates to send at time t [s] (since the operator's start) for the pose (x, y, z, q)."""
        pose = np.asarray(pose, dtype=float)
        dt = 0.0 if self.last_t is None else max(t - self.last_t, 0.0)
        self.last_t = t
        if self.intended is None:
            self.intended = pose.copy()
            self.aim = pose.copy()
        v = np.zeros(4)   # what the hand does, before looking at the bucket
        pace = self.pace(t)
        if self.task == 'return':
            v = self._return(t, dt, pace, pose)
        elif self.phase == 'wait' and t >= self.reaction:
            self._enter('lift', t)
            # Lifting with q kept at 3.1 rad would take the bucket joint past its limit (the
            # bucket curls as the boom rises): a person rolls it out a little on the way.
            self.lift = Move([0.0, 0.0, self.carry_z - pose[2], self.carry_q - pose[3]],
                             self.lift_speed, LIFT_SHAPE, self.hesitations['lift'])
            self.aim[2:] = (self.carry_z, self.carry_q)
        if self.phase in ('lift', 'lift_and_swing', 'swing_and_dump', 'dump'):
            v += self.lift.step(t, dt, pace)
            if self.phase == 'lift' and self.lift.u >= self.swing_after:
                self._enter('lift_and_swing', t)
                self.travel_start = t + self.swing_delay
            if self.phase != 'lift' and t >= self.travel_start:
                if self.travel is None:
                    self._start_travel()
                rate = self.travel.step(t, dt, pace)[0]   # d(path share)/dt [1/s]
                v[:2] += rate * self._path_tangent(self.path_share + 0.5 * rate * dt)
                self.path_share = min(self.path_share + rate * dt, 1.0)
        if self.phase == 'lift_and_swing' and self.lift.done and self.travel is not None \
                and self.travel.u >= self.dump_at:
            # The swing slows down over the bed: the person opens the bucket as it does.
            self._enter('swing_and_dump', t)
            self.dump = Approach(self.dump_q - self.intended[3], self.dump_rate, DUMP_RISE,
                                 DUMP_TC, DUMP_TOL, self.hesitations['dump'])
            self.aim[3] = self.dump_q
        if self.phase in ('swing_and_dump', 'dump'):
            v[3] += self.dump.step(t, self.dump_q - self.intended[3], pace)
            if self.phase == 'swing_and_dump' and self.travel.done:
                self._enter('dump', t)
            if self.phase == 'dump' and self.dump.done and self._arrived(t, pose):
                self._enter('done', t)
                self.done_time = t
        # The waver off the straight line (as a rate: the change of the offset).
        offset = self._offset(t)
        if dt > 0.0:
            v[:3] += (offset - self.last_offset) / dt
        self.last_offset = offset
        self.intended += v * dt
        if self.phase == 'done':
            return OperatorCommand('task', np.zeros(4), 'done', True)
        # Looking at the bucket: steer it back towards where the hand meant it to be (what the
        # machine did not follow), and a little tremor.
        v = v + STEER * (self.intended - pose)
        n = self._noise(t)
        speed = float(np.linalg.norm(v[:3]))
        v[:3] += self.tremor * speed * n[3:6] * np.array([1.0, 1.0, 0.5])
        v[3] += self.tremor * abs(v[3]) * n[6]
        return OperatorCommand('task', v, self.phase, False)


def simulate(profile: OperatorProfile, kin, q0: Sequence[float], teleop=None,
             dt: float = 0.01, duration: float = 40.0, tail: float = 1.0):
    """Run the operator against a teleop reference with perfect tracking (a kinematic check).

    kin: ExcavatorKinematics; teleop: a teleop_reference.TeleopReference (default: one with
    DEMO_TELEOP's limits, as the shipped demonstrations were recorded); the measured joints are
    the reference itself. Returns (t (N,) [s], joints (N, 4) [rad], commands (N, 4), phases (N,)
    list) until tail [s] after done.
    """
    from .teleop_reference import TeleopConfig, TeleopReference
    tele = teleop or TeleopReference(kin, TeleopConfig(**DEMO_TELEOP))
    q = np.asarray(q0, dtype=float)
    tele.start(q, np.zeros(4), 0.0)
    times, joints, commands, phases = [], [], [], []
    t = 0.0
    while t <= duration:
        cmd = profile.command(t, kin.fk(q))
        tele.command(cmd.mode, cmd.velocity, t)
        step = tele.step(t, q, dt if times else 0.0)
        q = step.q
        times.append(t)
        joints.append(q.copy())
        commands.append(cmd.velocity.copy())
        phases.append(cmd.phase)
        if cmd.done and t - profile.done_time >= tail:
            break
        t = round(t + dt, 9)
    return np.asarray(times), np.asarray(joints), np.asarray(commands), phases
