"""The scripted operator's dig: into the pile's face, a drag that fills the bucket, the curl,
and the lift to where the load starts (no rclpy).

Two tasks, with the same interface as operator_profile.OperatorProfile (command(t, pose) once
per joint state; rates x, y, z [m/s] and q [rad/s] for TeleopCommand mode 'task'):

- 'approach': from where the return left the bucket (the dig pose, about (7.0, 0, 2.95) m),
  to the entry: the bucket's tip 0.5 m above the pile's face, teeth down (q 1.2 rad), on the
  line from the swing axis through the pile's centre. Not part of the primitive: the planner
  puts the entry where perception says to dig.
- 'dig': from the entry, the dig itself, recorded as the demonstration `demo_dig`:
  1. penetrate: the tip goes down into the face to `depth` below its surface (0.5 m plus
     the depth, at about 0.5 m/s);
  2. drag (crowd): the tip is pulled towards the machine along the face, `drag` metres at the
     same depth below the surface, while the bucket curls from 1.2 to 1.7 rad;
  3. curl: the bucket closes to 2.7 rad while the tip rises 0.4 m out of the cut;
  4. lift: the pivot goes to the load's start, (7.0, 0, 2.95) m at q 3.1 rad, the bucket
     curled round its load.

Each move has a bell-shaped speed (operator_profile.BELL) and the next one starts as the last
ends; the person steers the bucket back towards where the hand meant it to be (STEER), which is
what keeps a drag going against the soil's resistance. The pile is what a person sees: a
frustum with a flat top (pile_surface), its centre given. Every draw comes from one seeded
generator: a seed gives the same operator every time.
"""
from __future__ import annotations

import math
from typing import Optional, Sequence

import numpy as np

from .operator_profile import ARRIVED, BELL, DIG_XYZ, Move, OperatorCommand, SETTLE_MAX, STEER

TIP = 1.5                 # [m] from the pivot to the tip along the bucket's chord
DIG_TASKS = ('approach', 'dig')
LOAD_START = (DIG_XYZ[0], DIG_XYZ[1], DIG_XYZ[2], 3.1)   # x, y, z [m], q [rad]
ENTRY_Q = 1.2             # [rad] teeth down, the mouth towards the machine
DRAG_Q = 1.7              # [rad] at the drag's end
CURL_Q = 2.7              # [rad] at the curl's end
ENTRY_HEIGHT = 0.5        # [m] of the tip above the face at the entry


def pile_surface(rho: float, mass: float = 30000.0, height: float = 1.8,
                 angle: float = math.radians(30.0), density: float = 1600.0) -> float:
    """The height [m] of a pile's surface `rho` [m] from its centre: a frustum with a flat top of
    `height` and slopes of `angle` holding `mass` [kg] (the simulator's starting pile)."""
    run = height / math.tan(angle)
    volume = mass / density
    # V = pi h / 3 (a^2 + a b + b^2), b = a + run: solve for the top's radius a >= 0.
    k = 3.0 * volume / (math.pi * height)
    a = max((-3.0 * run + math.sqrt(max(9.0 * run * run - 12.0 * (run * run - k), 0.0))) / 6.0,
            0.0)
    return float(np.clip((a + run - rho) * math.tan(angle), 0.0, height))


def tip_to_pivot(radial: np.ndarray, r: float, z: float, q: float) -> np.ndarray:
    """The pivot pose [x, y, z, q] that puts the tip at distance r [m] from the swing axis along
    the unit vector `radial`, at height z [m], with the bucket at pitch q [rad] (positive pitch
    turns the chord from x towards -z: the tip is at (cos q, -sin q) TIP from the pivot)."""
    rp = r - TIP * math.cos(q)
    return np.array([rp * radial[0], rp * radial[1], z + TIP * math.sin(q), q])


class DigProfile:
    """The scripted operator's approach or dig; call command(t, pose) once per measurement.

    pile_xy: the pile's centre [m] in base_link; pile_mass [kg]; seed: every random choice.
    """

    def __init__(self, pile_xy: Sequence[float] = (9.5, -1.5), seed: int = 0,
                 task: str = 'dig', pile_mass: float = 30000.0):
        if task not in DIG_TASKS:
            raise ValueError(f'task must be one of {DIG_TASKS}, got {task!r}')
        self.task = task
        self.seed = int(seed)
        rng = np.random.default_rng(self.seed)
        u = rng.uniform
        pile = np.asarray(pile_xy, dtype=float)
        self.centre_distance = float(np.linalg.norm(pile))
        if not 6.0 <= self.centre_distance <= 12.0:
            raise ValueError(f'the pile centre must be 6 to 12 m from the swing axis for the '
                             f'scripted dig, got {self.centre_distance:.2f} m')
        self.radial = pile / self.centre_distance
        self.pile_mass = float(pile_mass)
        # Where and how deep a person cuts: the tip into the face where it is about 0.9 m high
        # (1.6 m in from its toe), 10 to 20 cm of the tip under it (the shell, lower, cuts more).
        self.face_r = self.centre_distance - 1.6 + u(-0.05, 0.05)   # [m] from the swing axis
        self.depth = u(0.10, 0.20)             # [m] of the tip below the surface
        self.drag = u(1.7, 1.9)                # [m] towards the machine
        self.speed = 0.7 * u(0.9, 1.1)         # [m/s] peak of the tip's moves in the soil
        self.curl_rate = 1.0 * u(0.9, 1.1)     # [rad/s] peak of the bucket's curl
        self.lift_speed = 1.4 * u(0.9, 1.1)    # [m/s] peak of the lift (the load's LIFT_SPEED)
        self.reaction = u(0.3, 0.5)            # [s] at rest before the first move
        self.entry = self.pivot_at(self.face_r, self.surface(self.face_r) + ENTRY_HEIGHT,
                                   ENTRY_Q)
        self.moves: list = []
        self.move: Optional[Move] = None
        self.intended: Optional[np.ndarray] = None
        self.aim = np.zeros(4)
        self.phase = 'wait'
        self.phase_start = 0.0
        self.last_t: Optional[float] = None
        self.settle_start = math.nan
        self.done_time = math.nan

    def surface(self, r: float) -> float:
        """The pile's surface [m] at r [m] from the swing axis on the dig's line."""
        return pile_surface(abs(self.centre_distance - r), self.pile_mass)

    def pivot_at(self, r: float, z: float, q: float) -> np.ndarray:
        return tip_to_pivot(self.radial, r, z, q)

    def waypoints(self) -> list:
        """(phase, pivot target [x, y, z, q], peak speed [m/s], peak turn rate [rad/s]) of the
        task's moves."""
        if self.task == 'approach':
            return [('approach', self.entry, 1.0, 1.0)]
        r1 = self.face_r - self.drag
        return [
            ('penetrate', self.pivot_at(self.face_r, self.surface(self.face_r) - self.depth,
                                        ENTRY_Q), self.speed, self.curl_rate),
            ('drag', self.pivot_at(r1, self.surface(r1) - self.depth, DRAG_Q), self.speed,
             self.curl_rate),
            ('curl', self.pivot_at(r1 - 0.2, self.surface(r1) + 0.4 - self.depth, CURL_Q),
             self.speed, self.curl_rate),
            ('lift', np.array(LOAD_START), self.lift_speed, self.curl_rate)]

    def _next_move(self, t: float) -> None:
        if not self.moves:
            self.move = None
            self.phase = 'settle'
            self.phase_start = t
            return
        phase, target, speed, rate = self.moves.pop(0)
        d = target - self.intended
        # As long as the slower of the pivot's travel and the bucket's turn needs.
        self.move = Move(d, speed, BELL)
        self.move.duration = max(BELL.peak * float(np.linalg.norm(d[:3])) / speed,
                                 BELL.peak * abs(d[3]) / rate, 0.6)
        self.aim = target.copy()
        self.phase = phase
        self.phase_start = t

    def command(self, t: float, pose: Sequence[float]) -> OperatorCommand:
        """Rates to send at time t [s] (since the operator's start) for the pose (x, y, z, q)."""
        pose = np.asarray(pose, dtype=float)
        dt = 0.0 if self.last_t is None else max(t - self.last_t, 0.0)
        self.last_t = t
        if self.intended is None:
            self.intended = pose.copy()
            self.aim = pose.copy()
        if self.phase == 'done':
            return OperatorCommand('task', np.zeros(4), 'done', True)
        v = np.zeros(4)
        if self.phase == 'wait' and t >= self.reaction:
            self.moves = self.waypoints()
            self._next_move(t)
        if self.move is not None:
            v = self.move.step(t, dt, 1.0)
            if self.move.done:
                self._next_move(t)
        self.intended = self.intended + v * dt
        if self.phase == 'settle':
            if math.isnan(self.settle_start):
                self.settle_start = t
            near = float(np.linalg.norm(self.aim[:3] - pose[:3])) <= ARRIVED
            if near or t - self.settle_start >= SETTLE_MAX:
                self.phase = 'done'
                self.done_time = t
                return OperatorCommand('task', np.zeros(4), 'done', True)
        return OperatorCommand('task', v + STEER * (self.intended - pose), self.phase, False)
