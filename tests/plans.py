"""Task-space plans for tests and benchmarks: minimum-jerk moves, and the TaskTrajectory message.

One place for the plans that tests/test_control_graph.py, tests/test_teleop_graph.py and
bench/bench_control.py send to control (bench/ imports it from here, as it does tests/graph.py):
a plan is a sum of minimum-jerk moves of the cylindrical coordinates r, phi (about the swing
axis), z and q of the bucket pivot, turned into x, y, z, q with their rates.
"""
import math

from excavator_common.timeutil import to_stamp
from excavator_interfaces.msg import TaskTrajectory
import numpy as np


def min_jerk_moves(t: np.ndarray, start: float, moves):
    """Sum of minimum-jerk moves (t0 [s], duration [s], target) from start: p, v, a."""
    p, v, a = np.full_like(t, start), np.zeros_like(t), np.zeros_like(t)
    value = start
    for t0, dur, target in moves:
        s = np.clip((t - t0) / dur, 0.0, 1.0)
        d = target - value
        p = p + d * (10 * s**3 - 15 * s**4 + 6 * s**5)
        v = v + d * (30 * s**2 - 60 * s**3 + 30 * s**4) / dur
        a = a + d * (60 * s - 180 * s**2 + 120 * s**3) / dur**2
        value = target
    return p, v, a


def cylindrical_plan(t, start, r_moves=(), phi_moves=(), z_moves=(), q_moves=()):
    """Task points (x, y, z, q) with velocities and accelerations, (N, 4) each, from the pose
    `start` (x, y, z, q); phi targets are absolute angles about the swing axis [rad]."""
    r, rd, rdd = min_jerk_moves(t, math.hypot(start[0], start[1]), r_moves)
    f, fd, fdd = min_jerk_moves(t, math.atan2(start[1], start[0]), phi_moves)
    z, zd, zdd = min_jerk_moves(t, start[2], z_moves)
    q, qd, qdd = min_jerk_moves(t, start[3], q_moves)
    c, s = np.cos(f), np.sin(f)
    pos = np.stack([r * c, r * s, z, q], 1)
    vel = np.stack([rd * c - r * s * fd, rd * s + r * c * fd, zd, qd], 1)
    acc = np.stack([rdd * c - 2 * rd * s * fd - r * c * fd**2 - r * s * fdd,
                    rdd * s + 2 * rd * c * fd - r * s * fd**2 + r * c * fdd, zdd, qdd], 1)
    return pos, vel, acc


def plan_msg(t, pos, vel, acc, start_s: float) -> TaskTrajectory:
    """The plan as control takes it, to start at sim time `start_s` [s]."""
    msg = TaskTrajectory()
    msg.header.stamp = to_stamp(start_s)
    msg.header.frame_id = 'base_link'
    msg.dims = ['x', 'y', 'z', 'q']
    msg.time_from_start = np.asarray(t, dtype=float).tolist()
    msg.positions = np.asarray(pos, dtype=float).ravel().tolist()
    msg.velocities = np.asarray(vel, dtype=float).ravel().tolist()
    msg.accelerations = np.asarray(acc, dtype=float).ravel().tolist()
    return msg
