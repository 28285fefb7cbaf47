"""Trajectory validation and time-indexed joint references for the controller (no rclpy).

A TaskTrajectory (the planner's plan: task points x, y, z [m], q [rad] with velocities and
accelerations at times from the plan's start) becomes a JointPlan only when all of it passes:

1. layout: dims exactly ['x', 'y', 'z', 'q']; at least 2 points; positions, velocities and
   accelerations each points x 4 values; every number finite; times >= 0 and increasing;
2. the knots: IK of every point (ExcavatorKinematics.ik_trajectory, seeded with the arm's
   current joints so that the swing stays continuous): a point out of reach or past a joint
   limit rejects the plan, naming the point; then the joint velocities J^-1 v of each point
   against the model's velocity_limit (which joint, by how much);
3. the start: point 0 must be where the arm is (task and joint tolerances), or the controller
   would have to jump;
4. between the knots: the plan is resampled on a uniform grid of sample_period [s] by quintic
   Hermite interpolation of the task positions, velocities and accelerations (exact for
   polynomial profiles up to degree 5, minimum-jerk ones included), and the grid is checked
   again the same way, so nothing that executes was left unchecked;
5. efforts: the feed-forward torques along the grid (RNEA with the payload) against the
   effort limits.

The grid's joint accelerations are qdd = J^-1 (a - Jdot qd), from the kinematics core
(ExcavatorKinematics.joint_accelerations), so that it stays the only kinematics module.

JointPlan.sample(t) then gives the references (q, qd, qdd) and the task reference at any time t
[s] since the plan's start, by cubic Hermite interpolation between grid samples: the controller
samples it at the sim-time stamp of each joint state.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Callable, Optional, Sequence, Tuple

import numpy as np

DIMS = ('x', 'y', 'z', 'q')


@dataclass
class FollowerConfig:
    """Validation limits and the resampling period (units in brackets)."""

    sample_period: float = 0.01           # [s] grid of the joint references
    velocity_limit_fraction: float = 1.0  # [-] share of the model's velocity_limit allowed
    effort_limit_fraction: float = 1.0    # [-] share of the effort limits the feed-forward may use
    start_tolerance: float = 0.05         # [m] point 0 vs the pivot's measured position
    start_tolerance_pitch: float = 0.05   # [rad] point 0 vs the bucket's measured pitch
    start_tolerance_joint: float = 0.10   # [rad] IK of point 0 vs the measured joints

    def problem(self) -> Optional[str]:
        """Why this configuration is unusable, or None."""
        checks = (('sample_period', 1e-4, 1.0), ('velocity_limit_fraction', 1e-3, 1.0),
                  ('effort_limit_fraction', 1e-3, 1.0), ('start_tolerance', 0.0, 10.0),
                  ('start_tolerance_pitch', 0.0, math.pi), ('start_tolerance_joint', 0.0,
                                                            math.pi))
        for name, low, high in checks:
            v = getattr(self, name)
            if not (math.isfinite(v) and low <= v <= high):
                return f'{name} = {v} is outside [{low}, {high}]'
        return None


@dataclass
class Reference:
    """The controller's reference at one time."""

    q: np.ndarray        # [rad]
    qd: np.ndarray       # [rad/s]
    qdd: np.ndarray      # [rad/s^2]
    task: np.ndarray     # x, y, z [m], q [rad]
    progress: float      # [0, 1]
    finished: bool       # t is at or past the plan's last point
    effort: Optional[np.ndarray] = None  # [N*m] the plan's extra feed-forward (None: none)


class JointPlan:
    """Joint references on a uniform grid of sim time, sampled by interpolation.

    t: (M,) [s] since the plan's start (the TaskTrajectory header stamp), increasing;
    q, qd, qdd: (M, 4) [rad, rad/s, rad/s^2]; task, task_vel: (M, 4) the task reference
    [m, rad] and its rate [m/s, rad/s]; points: the number of points of the original plan;
    effort: (M, 4) [N*m] the plan's extra feed-forward (TaskTrajectory.efforts), or None.
    """

    def __init__(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                 task: np.ndarray, task_vel: np.ndarray, points: int,
                 effort: Optional[np.ndarray] = None):
        self.t, self.q, self.qd, self.qdd = t, q, qd, qdd
        self.task, self.task_vel = task, task_vel
        self.points = points
        self.effort = effort

    @property
    def start(self) -> float:
        return float(self.t[0])

    @property
    def end(self) -> float:
        return float(self.t[-1])

    @property
    def final_q(self) -> np.ndarray:
        return self.q[-1].copy()

    def sample(self, t: float) -> Reference:
        """The reference at t [s] since the plan's start.

        Before the first point: point 0 at rest. After the last: the last point at rest
        (finished). In between: cubic Hermite on (q, qd) and (task, task_vel) between grid
        samples, qdd and the extra effort linear (none outside the plan: the arm at rest meets
        no resistance that it does not push against).
        """
        zero = np.zeros(4)
        if not t > self.t[0]:  # also catches nan
            return Reference(self.q[0].copy(), zero, zero.copy(), self.task[0].copy(), 0.0,
                             False)
        if t >= self.t[-1]:
            return Reference(self.q[-1].copy(), zero, zero.copy(), self.task[-1].copy(), 1.0,
                             True)
        k = int(np.searchsorted(self.t, t, side='right')) - 1
        k = min(max(k, 0), len(self.t) - 2)
        h = self.t[k + 1] - self.t[k]
        s = (t - self.t[k]) / h
        q, qd = _hermite3(self.q[k], self.qd[k], self.q[k + 1], self.qd[k + 1], h, s)
        x, _ = _hermite3(self.task[k], self.task_vel[k], self.task[k + 1], self.task_vel[k + 1],
                         h, s)
        qdd = (1.0 - s) * self.qdd[k] + s * self.qdd[k + 1]
        progress = (t - self.t[0]) / (self.t[-1] - self.t[0])
        effort = None if self.effort is None else \
            (1.0 - s) * self.effort[k] + s * self.effort[k + 1]
        return Reference(q, qd, qdd, x, float(progress), False, effort)


@dataclass
class Validation:
    """The verdict on a plan: a JointPlan, or one sentence and the first failing point."""

    ok: bool
    reason: str
    index: int = -1                  # first failing point of the original plan; -1: none / all
    plan: Optional[JointPlan] = None


def _hermite3(p0, v0, p1, v1, h: float, s: float) -> Tuple[np.ndarray, np.ndarray]:
    """Cubic Hermite value and derivative at s in [0, 1] of a segment of length h [s]."""
    s2, s3 = s * s, s * s * s
    h00, h10, h01, h11 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2
    d00, d10, d01, d11 = 6 * s2 - 6 * s, 3 * s2 - 4 * s + 1, -6 * s2 + 6 * s, 3 * s2 - 2 * s
    p = h00 * p0 + h10 * h * v0 + h01 * p1 + h11 * h * v1
    v = (d00 * p0 + d01 * p1) / h + d10 * v0 + d11 * v1
    return p, v


def quintic_resample(times: np.ndarray, P: np.ndarray, V: np.ndarray, A: np.ndarray,
                     period: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Resample (N, D) positions/velocities/accelerations at times (N,) [s] every period [s].

    Quintic Hermite per segment (matches p, v, a at both ends: C2, exact for polynomials up to
    degree 5). The grid is times[0] + k period, plus times[-1] when it is not on the grid.
    Returns (t, P, V, A) on the grid.
    """
    t0, t1 = float(times[0]), float(times[-1])
    n = int(math.floor((t1 - t0) / period + 1e-9))
    grid = t0 + period * np.arange(n + 1)
    if t1 - grid[-1] > 1e-9 * max(1.0, abs(t1)):
        grid = np.append(grid, t1)
    else:
        grid[-1] = t1
    k = np.clip(np.searchsorted(times, grid, side='right') - 1, 0, len(times) - 2)
    h = (times[k + 1] - times[k])[:, None]
    tau = (grid - times[k])[:, None]
    p0, v0, a0 = P[k], V[k], A[k]
    p1, v1, a1 = P[k + 1], V[k + 1], A[k + 1]
    dp = p1 - p0
    c3 = (20 * dp - (8 * v1 + 12 * v0) * h - (3 * a0 - a1) * h ** 2) / (2 * h ** 3)
    c4 = (-30 * dp + (14 * v1 + 16 * v0) * h + (3 * a0 - 2 * a1) * h ** 2) / (2 * h ** 4)
    c5 = (12 * dp - 6 * (v1 + v0) * h + (a1 - a0) * h ** 2) / (2 * h ** 5)
    c2 = a0 / 2.0
    pos = p0 + tau * (v0 + tau * (c2 + tau * (c3 + tau * (c4 + tau * c5))))
    vel = v0 + tau * (2 * c2 + tau * (3 * c3 + tau * (4 * c4 + tau * 5 * c5)))
    acc = 2 * c2 + tau * (6 * c3 + tau * (12 * c4 + tau * 20 * c5))
    return grid, pos, vel, acc


def parse_efforts(efforts: Sequence[float], n: int):
    """TaskTrajectory.efforts for n points: None (empty), an (n, 4) array [N*m], or a
    Validation that says what is wrong."""
    arr = np.asarray(efforts, dtype=float)
    if arr.size == 0:
        return None
    if arr.size != 4 * n:
        return Validation(False, f'efforts has {arr.size} values, but {n} points x 4 joints '
                          f'need {4 * n} (or none)')
    arr = arr.reshape(n, 4)
    bad = ~np.isfinite(arr)
    if np.any(bad):
        i, j = (int(v) for v in np.argwhere(bad)[0])
        return Validation(False, f'point {i}: efforts[{j}] is {arr[i, j]}, not a finite number',
                          i)
    return arr


def parse_layout(dims: Sequence[str], times: Sequence[float], positions: Sequence[float],
                 velocities: Sequence[float], accelerations: Sequence[float]):
    """Check the flat TaskTrajectory layout; return (times, P, V, A) arrays or a Validation.

    The arrays are (N,) [s] and (N, 4) row-major, as in the message.
    """
    dims = list(dims)
    if dims != list(DIMS):
        return Validation(False, f'dims must be {list(DIMS)} in this order, got {dims}')
    t = np.asarray(times, dtype=float)
    n = t.size
    if n < 2:
        return Validation(False, f'a trajectory needs at least 2 points, got {n}')
    arrays = {}
    for name, values in (('positions', positions), ('velocities', velocities),
                         ('accelerations', accelerations)):
        arr = np.asarray(values, dtype=float)
        if arr.size != 4 * n:
            return Validation(False, f'{name} has {arr.size} values, but {n} points (the length '
                              f'of time_from_start) x 4 dims need {4 * n}')
        arrays[name] = arr.reshape(n, 4)
    bad_t = ~np.isfinite(t)
    if np.any(bad_t):
        i = int(np.argmax(bad_t))
        return Validation(False, f'point {i}: time_from_start is {t[i]}, not a finite number',
                          i)
    for name, arr in arrays.items():
        bad = ~np.isfinite(arr)
        if np.any(bad):
            i, j = (int(v) for v in np.argwhere(bad)[0])
            return Validation(False, f'point {i}: {name}[{DIMS[j]}] is {arr[i, j]}, not a finite '
                              'number', i)
    if t[0] < 0.0:
        return Validation(False, f'point 0: time_from_start is {t[0]:g} s; times must be >= 0',
                          0)
    steps = np.diff(t)
    if np.any(steps <= 0.0):
        i = int(np.argmax(steps <= 0.0)) + 1
        return Validation(False, f'time_from_start must increase: point {i} at {t[i]:g} s is '
                          f'not after point {i - 1} at {t[i - 1]:g} s', i)
    return t, arrays['positions'], arrays['velocities'], arrays['accelerations']


def _fmt(v: Sequence[float]) -> str:
    return '(' + ', '.join(f'{x:.4g}' for x in v) + ')'


def _velocity_problem(kin, qd: np.ndarray, limit: np.ndarray) -> Optional[Tuple[int, str]]:
    """First row whose joint rates exceed the limit: (row, 'boom_joint needs ... over ...')."""
    over = np.abs(qd) - limit
    bad = np.any(over > 0.0, axis=1)
    if not np.any(bad):
        return None
    i = int(np.argmax(bad))
    j = int(np.argmax(over[i]))
    need = abs(qd[i, j])
    return i, (f'{kin.joint_names[j]} needs {need:.3f} rad/s, {over[i, j]:.3f} rad/s '
               f'({100.0 * over[i, j] / limit[j]:.0f} %) over its limit {limit[j]:.3f} rad/s')


def joint_accelerations(kin, q: np.ndarray, qd: np.ndarray, P: np.ndarray, A: np.ndarray,
                        seed: np.ndarray) -> np.ndarray:
    """qdd = J^-1 (a - Jdot qd) at solved joints q (N, 4) for task accelerations A (N, 4)
    (kin.joint_accelerations; P and seed, the task points and the IK's seed, are not needed)."""
    return kin.joint_accelerations(np.asarray(q, dtype=float), np.asarray(qd, dtype=float),
                                   np.asarray(A, dtype=float))


def validate(kin, dims: Sequence[str], times: Sequence[float], positions: Sequence[float],
             velocities: Sequence[float], accelerations: Sequence[float],
             q_now: Optional[Sequence[float]], config: FollowerConfig,
             effort: Optional[Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]] = None,
             efforts: Sequence[float] = ()) -> Validation:
    """Check a whole plan before any motion; return a JointPlan or the reason it is rejected.

    kin: ExcavatorKinematics; q_now: the measured joints [rad] (None: not known yet);
    effort(q, qd, qdd) -> tau [N*m]: the controller's feed-forward, checked against
    effort_limit_fraction x effort_limit along the grid (None: not checked); efforts: the
    plan's extra feed-forward (TaskTrajectory.efforts, flat; empty: none), resampled onto the
    grid and trimmed to what those limits leave beside the model's.
    """
    parsed = parse_layout(dims, times, positions, velocities, accelerations)
    if isinstance(parsed, Validation):
        return parsed
    t, P, V, A = parsed
    n = t.size
    extra = parse_efforts(efforts, n)
    if isinstance(extra, Validation):
        return extra
    if q_now is None:
        return Validation(False, 'no joint state received yet: the plan cannot be checked '
                          "against the arm's pose; is the simulator (or the machine) running?")
    q_now = np.asarray(q_now, dtype=float)
    if q_now.shape != (4,) or not np.all(np.isfinite(q_now)):
        return Validation(False, f'the measured joints {q_now} are not 4 finite values')
    vlim = config.velocity_limit_fraction * np.asarray(kin.velocity_limit, dtype=float)

    # 2. the knots.
    knots = kin.ik_trajectory(P, V, q_now)
    if not knots.success:
        return Validation(False, f'IK: {knots.reason}', knots.bad_index)
    found = _velocity_problem(kin, knots.qd, vlim)
    if found:
        i, why = found
        return Validation(False, f'point {i} (t = {t[i]:.3f} s): {why}', i)

    # 3. the start.
    here = kin.fk(q_now)
    dist = float(np.linalg.norm(P[0, :3] - here[:3]))
    dpitch = abs(math.remainder(P[0, 3] - here[3], 2.0 * math.pi))
    if dist > config.start_tolerance or dpitch > config.start_tolerance_pitch:
        return Validation(False, f'point 0 {_fmt(P[0])} [m, m, m, rad] is {dist:.3f} m and '
                          f'{dpitch:.3f} rad from where the bucket is {_fmt(here)} (tolerance '
                          f'{config.start_tolerance:g} m, {config.start_tolerance_pitch:g} rad): '
                          'plan from the current pose', 0)
    djoint = np.abs(knots.q[0] - q_now)
    if np.max(djoint) > config.start_tolerance_joint:
        j = int(np.argmax(djoint))
        return Validation(False, f'point 0 needs {kin.joint_names[j]} = {knots.q[0, j]:.3f} rad '
                          f'but it is at {q_now[j]:.3f} rad ({djoint[j]:.3f} rad apart, tolerance '
                          f'{config.start_tolerance_joint:g} rad): the IK reaches it on another '
                          'branch', 0)

    # 4. between the knots, on the grid that executes.
    tg, Pg, Vg, Ag = quintic_resample(t, P, V, A, config.sample_period)

    def near(k: int) -> Tuple[int, str]:
        i = int(min(max(np.searchsorted(t, tg[k], side='right') - 1, 0), n - 2))
        return i, f'between points {i} and {i + 1} (t = {tg[k]:.3f} s)'

    grid = kin.ik_trajectory(Pg, Vg, q_now)
    if not grid.success:
        k = grid.bad_index
        prev = q_now if k == 0 else grid.q[k - 1]
        single = kin.ik(Pg[k], prev if np.all(np.isfinite(prev)) else q_now)
        i, where = near(k)
        why = single.reason if not single.success else 'the IK did not converge there'
        return Validation(False, f'IK {where}: {why}', i)
    found = _velocity_problem(kin, grid.qd, vlim)
    if found:
        k, why = found
        i, where = near(k)
        return Validation(False, f'{where}: {why}', i)
    qdd = joint_accelerations(kin, grid.q, grid.qd, Pg, Ag, q_now)
    if not np.all(np.isfinite(qdd)):
        k = int(np.argmax(~np.all(np.isfinite(qdd), axis=1)))
        i, where = near(k)
        return Validation(False, f'{where}: the joint accelerations are not finite', i)

    # 5. efforts of the feed-forward. The plan's own (a prediction, of the soil say) are trimmed
    # to what the limits leave beside the model's: the feedback takes up the rest.
    extra_g = None if extra is None else \
        np.column_stack([np.interp(tg, t, extra[:, j]) for j in range(4)])
    if effort is not None:
        elim = config.effort_limit_fraction * np.asarray(kin.effort_limit, dtype=float)
        for k in range(tg.size):
            tau = effort(grid.q[k], grid.qd[k], qdd[k])
            over = np.abs(tau) - elim
            if np.any(over > 0.0):
                j = int(np.argmax(over))
                i, where = near(k)
                return Validation(False, f'{where}: {kin.joint_names[j]} needs '
                                  f'{abs(tau[j]) / 1e3:.1f} kN*m of feed-forward (gravity with '
                                  f'the payload, inertia, damping), over its '
                                  f'{elim[j] / 1e3:.1f} kN*m limit: slow the plan down', i)
            if extra_g is not None:
                extra_g[k] = np.clip(tau + extra_g[k], -elim, elim) - tau

    plan = JointPlan(tg, grid.q, grid.qd, qdd, Pg, Vg, n, extra_g)
    return Validation(True, f'accepted: {n} points over {t[-1] - t[0]:.2f} s, checked on a '
                      f'{config.sample_period * 1e3:g} ms grid of {tg.size} samples', -1, plan)
