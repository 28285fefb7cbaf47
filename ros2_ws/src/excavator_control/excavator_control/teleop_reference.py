"""Teleoperation: integrate commanded rates into the controller's joint reference (no rclpy).

An operator (the keyboard UI, a joystick, the scripted operator) sends rates on teleop/command
(excavator_interfaces/TeleopCommand): joint rates [rad/s] in joint order, or task rates of the
bucket pivot x, y, z [m/s] in base_link and of the bucket pitch q [rad/s]. TeleopReference turns
them into the reference (q, qd, qdd) that the joint controller tracks, one step per joint state:

1. the wanted joint rates: joint mode clips each rate to speed_fraction x the model's velocity
   limit; task mode first limits the pivot's speed (task_speed_limit [m/s], keeping the
   direction) and the pitch rate (pitch_rate_limit [rad/s]), maps them to joint rates with the
   kinematics core at the reference pose (ExcavatorKinematics.joint_velocities, damped near
   singularities) and then scales all four down by one factor until every joint is within its
   limit, so that the pivot keeps the commanded direction;
2. the joint limits: each joint may move towards a limit only as fast as it can still stop
   limit_margin [rad] before it with its acceleration limit (|qd| <= sqrt(2 a d)); joint mode
   applies this per joint (the others go on), task mode scales the whole motion (the pivot
   stops rather than leaving its line);
3. the acceleration limits accel_limit [rad/s^2] per joint (what the actuators can give with a
   full bucket, with a margin for the feedback): joint mode per joint, task mode one factor for
   the whole change of rate (again: the direction is kept);
4. integration: q += (qd_old + qd_new) / 2 dt; the reference never goes past limit_margin
   inside the joint limits (nor further out, if it starts there), and never leads the
   measured joints by more than max_lead [rad] (an arm that is stuck does not leave its
   reference running away); a joint stopped by either gets rate 0; qdd = (qd_new - qd_old) /
   dt for the feed-forward.

The deadman: when no command has come for deadman_timeout [s] of sim time, the wanted rates are
zero; the reference comes to rest within the acceleration limits and then holds (finished). Every
time here is sim time; nothing reads a wall clock.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Optional, Sequence

import numpy as np

MODES = ('joint', 'task')


@dataclass
class TeleopConfig:
    """Limits of teleoperation; units in brackets."""

    deadman_timeout: float = 0.3     # [s] of sim time without a command: come to rest and hold
    speed_fraction: float = 0.9      # [-] share of the model's joint velocity limits
    task_speed_limit: float = 3.0    # [m/s] largest pivot speed in task mode
    pitch_rate_limit: float = 1.2    # [rad/s] largest bucket pitch rate in task mode
    accel_limit: Sequence[float] = field(
        default_factory=lambda: [0.3, 1.0, 1.5, 3.0])  # [rad/s^2] per joint
    limit_margin: float = 0.02       # [rad] the reference stops this far inside the limits
    max_lead: float = 0.1            # [rad] largest lead of the reference over the measurement

    def problem(self) -> Optional[str]:
        """Why this configuration is unusable, or None."""
        for name, low, high in (('deadman_timeout', 0.01, 10.0), ('speed_fraction', 0.01, 1.0),
                                ('task_speed_limit', 0.01, 10.0),
                                ('pitch_rate_limit', 0.01, 10.0), ('limit_margin', 0.0, 0.5),
                                ('max_lead', 0.001, 1.0)):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and low <= v <= high):
                return f'{name} = {v} is outside [{low}, {high}]'
        acc = np.asarray(self.accel_limit, dtype=float)
        if acc.shape != (4,) or not np.all(np.isfinite(acc)) or np.any(acc <= 0.0):
            return f'accel_limit must be 4 finite values > 0 [rad/s^2], got {acc.tolist()}'
        return None


def command_problem(mode: str, velocity: Sequence[float]) -> Optional[str]:
    """Why a teleop command cannot be used (a sentence), or None."""
    if mode not in MODES:
        return f"mode must be 'joint' or 'task', got {mode!r}"
    v = np.asarray(velocity, dtype=float)
    if v.shape != (4,):
        return f'velocity must have 4 values, got {v.size}'
    if not np.all(np.isfinite(v)):
        return f'velocity must be finite, got {v.tolist()}'
    return None


@dataclass
class TeleopStep:
    """The reference after one step, and what limited it."""

    q: np.ndarray          # [rad]
    qd: np.ndarray         # [rad/s]
    qdd: np.ndarray        # [rad/s^2]
    expired: bool          # the deadman has run out (no command for deadman_timeout)
    finished: bool         # expired and at rest: hold q from now on
    at_limit: bool         # a joint limit slowed or stopped the commanded motion
    leash: bool            # the arm lags: the reference was held within max_lead of it


class TeleopReference:
    """The joint reference driven by teleop commands.

    kin: an ExcavatorKinematics (not shared with another thread); config: TeleopConfig.
    start() takes over from a reference (the held pose, or a plan's reference at that time);
    command() takes each command; step() advances the reference to the sim time of a joint
    state.
    """

    def __init__(self, kin, config: Optional[TeleopConfig] = None):
        self.kin = kin
        self.config = config or TeleopConfig()
        why = self.config.problem()
        if why:
            raise ValueError(why)
        self.lower = np.asarray(kin.lower, dtype=float)
        self.upper = np.asarray(kin.upper, dtype=float)
        self.vlim = np.asarray(kin.velocity_limit, dtype=float)
        self.q = np.zeros(4)
        self.qd = np.zeros(4)
        self.t = 0.0
        self.mode = 'joint'
        self.velocity = np.zeros(4)
        self.command_time = -math.inf   # [s] sim time the newest command was taken
        self.moved_time = -math.inf     # [s] sim time of the newest non-zero command
        self.active = False

    # --- taking over and commands ----------------------------------------------------------
    def start(self, q: Sequence[float], qd: Sequence[float], t: float) -> None:
        """Take over the reference (q [rad], qd [rad/s]) at sim time t [s]."""
        self.q = np.clip(np.asarray(q, dtype=float), self.lower, self.upper)
        self.qd = np.asarray(qd, dtype=float).copy()
        self.t = float(t)
        self.velocity = np.zeros(4)
        self.command_time = -math.inf
        self.moved_time = -math.inf
        self.active = True

    def stop(self) -> None:
        self.active = False
        self.qd = np.zeros(4)
        self.velocity = np.zeros(4)

    def command(self, mode: str, velocity: Sequence[float], t: float) -> Optional[str]:
        """Take a command received at sim time t [s]; return why it was refused, or None."""
        why = command_problem(mode, velocity)
        if why:
            return why
        self.mode = mode
        self.velocity = np.asarray(velocity, dtype=float).copy()
        self.command_time = float(t)
        if np.any(self.velocity != 0.0):
            self.moved_time = float(t)
        return None

    def driving(self, t: float) -> bool:
        """True while a non-zero command is within the deadman timeout, or the arm moves."""
        return self.active and (t - self.moved_time <= self.config.deadman_timeout
                                or bool(np.any(self.qd != 0.0)))

    # --- the reference ----------------------------------------------------------------------
    def wanted_rates(self, t: float) -> np.ndarray:
        """Joint rates [rad/s] the newest command asks for at the reference, within the speeds."""
        cfg = self.config
        if t - self.command_time > cfg.deadman_timeout or not np.any(self.velocity != 0.0):
            return np.zeros(4)
        vmax = cfg.speed_fraction * self.vlim
        if self.mode == 'joint':
            return np.clip(self.velocity, -vmax, vmax)
        v = self.velocity.copy()
        speed = float(np.linalg.norm(v[:3]))
        if speed > cfg.task_speed_limit:
            v[:3] *= cfg.task_speed_limit / speed
        v[3] = min(max(v[3], -cfg.pitch_rate_limit), cfg.pitch_rate_limit)
        qd = self.kin.joint_velocities(self.q, v)
        if not np.all(np.isfinite(qd)):
            return np.zeros(4)
        ratio = float(np.max(np.abs(qd) / vmax))
        return qd / ratio if ratio > 1.0 else qd

    def _limit_speeds(self, wanted: np.ndarray, uniform: bool) -> tuple:
        """Slow motions towards a joint limit so that each can stop limit_margin before it."""
        cfg = self.config
        acc = np.asarray(cfg.accel_limit, dtype=float)
        room = np.where(wanted > 0.0, self.upper - cfg.limit_margin - self.q,
                        self.q - (self.lower + cfg.limit_margin))
        room = np.where(np.isfinite(room), room, math.inf)
        allowed = np.sqrt(2.0 * acc * np.maximum(room, 0.0))
        over = np.abs(wanted) > allowed
        if not np.any(over):
            return wanted, False
        if uniform:
            scale = float(np.min(np.where(over, allowed / np.abs(wanted), 1.0)))
            return wanted * scale, True
        return np.clip(wanted, -allowed, allowed), True

    def step(self, t: float, q_measured: Sequence[float], dt: float) -> TeleopStep:
        """Advance the reference by dt [s] to sim time t [s] (dt 0: no integration)."""
        cfg = self.config
        expired = t - self.command_time > cfg.deadman_timeout
        wanted = self.wanted_rates(t)
        uniform = self.mode == 'task'
        wanted, at_limit = self._limit_speeds(wanted, uniform)
        qd_old = self.qd
        leash = False
        if dt > 0.0:
            acc = np.asarray(cfg.accel_limit, dtype=float)
            delta = wanted - qd_old
            room = acc * dt
            if uniform:
                worst = float(np.max(np.abs(delta) / room))
                qd_new = qd_old + (delta / worst if worst > 1.0 else delta)
            else:
                qd_new = qd_old + np.clip(delta, -room, room)
            q_new = self.q + 0.5 * (qd_old + qd_new) * dt
            # The braking curve is followed a step late: clip what is left of the overshoot at
            # the margin (a reference that starts inside the margin may only move inwards).
            lo = np.minimum(self.lower + cfg.limit_margin, self.q)
            hi = np.maximum(self.upper - cfg.limit_margin, self.q)
            clipped = np.clip(q_new, np.maximum(lo, self.lower), np.minimum(hi, self.upper))
            stopped = clipped != q_new
            qm = np.asarray(q_measured, dtype=float)
            leashed = np.clip(clipped, qm - cfg.max_lead, qm + cfg.max_lead)
            leash = bool(np.any(leashed != clipped))
            stopped |= leashed != clipped
            # A stopped joint gets no feed-forward of the stop (it would be a spike of qd / dt).
            qdd = np.where(stopped, 0.0, (qd_new - qd_old) / dt)
            qd_new = np.where(stopped, 0.0, qd_new)
            at_limit = at_limit or bool(np.any(clipped != q_new))
            self.q, self.qd = leashed, qd_new
        else:
            qdd = np.zeros(4)
        self.t = float(t)
        # Round-off must not keep a stop from finishing: under 1e-9 rad/s is rest.
        if expired and np.all(np.abs(self.qd) < 1e-9):
            self.qd = np.zeros(4)
        finished = expired and not np.any(self.qd != 0.0)
        return TeleopStep(self.q.copy(), self.qd.copy(), qdd, expired, finished, at_limit,
                          leash)
