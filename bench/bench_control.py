#!/usr/bin/env python3
"""Control: the cost of checking a plan, and the control loop's period while the simulator runs.

    python bench/bench_control.py [--repeats N] [--seconds S] [--stereo] [--skip-graph]

1. A 1000-point plan (10 s at 100 Hz: lift, swing 90 deg, dump, minimum-jerk) through the
   follower's validation path (excavator_control.follower.validate): the IK of the knots alone
   (ExcavatorKinematics.ik_trajectory, what the issue asks for), then the whole check without
   and with the feed-forward effort check (the latter is what the node runs).
2. scripts/start_sim.sh (real_time_factor 1, lasers on, stereo only with --stereo) and
   scripts/start_control.sh as separate processes; this process receives every
   /effort_controller/commands message and notes the wall time (time.monotonic) and the sim
   time (the newest /clock) at its arrival. Intervals between consecutive commands: p50, p99,
   max. The sim-time intervals have the /clock's 10 ms resolution: 10 ms means one command per
   joint state, 20 ms a joint state without a command. Also the control process's CPU use.
Prints a markdown table (the figures go to docs/BENCHMARKS.md).
"""
import argparse
import math
import os
from pathlib import Path
import platform
import signal
import sys
import threading
import time

from excavator_control.follower import FollowerConfig, validate
from excavator_control.pid import FeedForward
from excavator_description.kinematics import ExcavatorKinematics
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / 'tests'))
from plans import cylindrical_plan  # noqa: E402, I100 - tests/plans.py, after the path
Q0 = np.array([0.0, -0.6, 1.5, 2.2])


def plan_1000(kin):
    """1000 points, 10 ms apart: lift and pull in, swing 90 deg left, lower q to dump."""
    start = kin.fk(Q0)
    t = np.arange(1000) * 0.01
    pos, vel, acc = cylindrical_plan(t, start, r_moves=[(0.0, 3.0, 5.5)],
                                     phi_moves=[(1.5, 5.0, math.pi / 2)],
                                     z_moves=[(0.0, 3.0, 4.5)],
                                     q_moves=[(0.0, 3.0, 3.0), (6.0, 3.9, 0.6)])
    return t, pos, vel, acc


def _timed(fn, repeats):
    fn()  # warm up
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return np.array(out) * 1e3


def bench_validation(repeats):
    kin = ExcavatorKinematics()
    t, pos, vel, acc = plan_1000(kin)
    cfg = FollowerConfig()
    ff = FeedForward(kin, 1600.0)
    flat = (list('xyzq'), t, pos.ravel(), vel.ravel(), acc.ravel())
    res = validate(kin, *flat, Q0, cfg, ff.torque)
    assert res.ok, res.reason
    rows = [
        ('IK of the 1000 knots (ik_trajectory, positions and J^-1 v)',
         _timed(lambda: kin.ik_trajectory(pos, vel, Q0), repeats)),
        ('whole check without efforts (layout, knots, start, 10 ms grid, qdd)',
         _timed(lambda: validate(kin, *flat, Q0, cfg), repeats)),
        ('whole check as the node runs it (with RNEA feed-forward efforts)',
         _timed(lambda: validate(kin, *flat, Q0, cfg, ff.torque), repeats)),
    ]
    return rows, res.plan


def _proc_cpu(root: int) -> float:
    """CPU seconds (user + system) of a process and all its descendants (from /proc)."""
    tick = os.sysconf('SC_CLK_TCK')
    parent, cpu = {}, {}
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / 'stat').read_text().rsplit(')', 1)[1].split()
        except OSError:
            continue
        pid = int(entry.name)
        parent[pid] = int(fields[1])
        cpu[pid] = (int(fields[11]) + int(fields[12])) / tick
    total = 0.0
    for pid in cpu:
        p = pid
        while p > 1 and p != root:
            p = parent.get(p, 0)
        if p == root:
            total += cpu[pid]
    return total


def bench_graph(seconds, stereo):
    from excavator_common.timeutil import stamp_s
    from graph import fresh_domain, Listener, ros_env, Script
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray

    domain = fresh_domain()
    env = ros_env(domain)
    logs = Path(os.environ.get('TMPDIR', '/tmp'))
    sim = Script(['start_sim.sh'] + ([] if stereo else ['--no-stereo']), env,
                 logs / f'bench_control_sim_{os.getpid()}.log')
    control = Script(['start_control.sh'], env, logs / f'bench_control_{os.getpid()}.log')
    listener = Listener('bench_control', domain)  # its own context on that domain
    node = listener.node
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                     history=HistoryPolicy.KEEP_LAST)
    clock = [math.nan]
    arrivals = []
    lock = threading.Lock()

    def on_clock(msg):
        clock[0] = stamp_s(msg.clock)

    def on_command(_msg):
        with lock:
            arrivals.append((time.monotonic(), clock[0]))
    node.create_subscription(Clock, '/clock', on_clock, qos)
    node.create_subscription(Float64MultiArray, '/effort_controller/commands', on_command, qos)
    try:
        deadline = time.monotonic() + 90.0
        while time.monotonic() < deadline and len(arrivals) < 200:
            time.sleep(0.1)
        if len(arrivals) < 200:
            raise RuntimeError('no commands: is the control process starting?\n'
                               + control.output()[-2000:] + sim.output()[-1000:])
        time.sleep(1.0)
        with lock:
            arrivals.clear()
        cpu0, wall0 = _proc_cpu(control.proc.pid), time.monotonic()
        time.sleep(seconds)
        cpu1, wall1 = _proc_cpu(control.proc.pid), time.monotonic()
        with lock:
            got = np.array(arrivals)
    finally:
        listener.close()
        control.stop(signal.SIGTERM)
        sim.stop(signal.SIGTERM)
    wall = np.diff(got[:, 0]) * 1e3
    simt = np.diff(got[:, 1]) * 1e3
    span = got[-1, 1] - got[0, 1]
    return {'wall': wall, 'sim': simt, 'count': len(got), 'sim_span': span,
            'rtf': span / (got[-1, 0] - got[0, 0]),
            'cpu': (cpu1 - cpu0) / (wall1 - wall0)}


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                cpu = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    load = os.getloadavg()[0]
    return f'{cpu}, {os.cpu_count()} cores, load average {load:.1f} at the start'


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--repeats', type=int, default=30)
    parser.add_argument('--seconds', type=float, default=20.0,
                        help='wall seconds of the control loop measurement [s]')
    parser.add_argument('--stereo', action='store_true', help='run the stereo process too')
    parser.add_argument('--skip-graph', action='store_true')
    args = parser.parse_args()
    print(f'machine: {machine()}\n')
    rows, plan = bench_validation(args.repeats)
    print(f'### Checking a 1000-point plan (follower validation path, {args.repeats} runs)\n')
    print('| step | median [ms] | p90 [ms] |')
    print('|---|---|---|')
    for name, ms in rows:
        print(f'| {name} | {np.median(ms):.2f} | {np.percentile(ms, 90):.2f} |')
    print(f'\n(the grid: {len(plan.t)} samples of 10 ms)\n')
    if args.skip_graph:
        return
    g = bench_graph(args.seconds, args.stereo)
    what = 'physics + lasers' + (' + stereo' if args.stereo else '')
    print(f'### Control loop period: {g["count"]} commands over {g["sim_span"]:.1f} s of sim time '
          f'({what}, real_time_factor 1, measured {g["rtf"]:.2f}); control process CPU '
          f'{100 * g["cpu"]:.0f} % of a core\n')
    print('| interval between commands | p50 [ms] | p99 [ms] | max [ms] |')
    print('|---|---|---|---|')
    for key, label in (('wall', 'wall time (arrival, time.monotonic)'),
                       ('sim', 'sim time (newest /clock at arrival)')):
        v = g[key]
        print(f'| {label} | {np.median(v):.1f} | {np.percentile(v, 99):.1f} | {v.max():.1f} |')
    missed = int(np.sum(g['sim'] > 15.0))
    print(f'\n{missed} of {len(g["sim"])} sim-time intervals over 15 ms (a joint state without a '
          'command).')


if __name__ == '__main__':
    main()
