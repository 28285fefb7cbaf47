#!/usr/bin/env python3
"""Stopping time and distance from swing speed with a full bucket: what the protective field
must cover.

    python bench/bench_stop.py [--stops 5] [--out runs/bench_stop.json]

Starts scripts/start_sim.sh (physics; its bucket starts full, 1600 kg), scripts/start_control.sh
(payload_kg 1600) and scripts/start_planner.sh (load_left learned from bags/demo_load_left).
For each stop: resets the sim, plans and executes a full load (load_left, the optimal timing,
to the default truck's goal), and calls /control/stop (the same stop as a protective stop:
supervisor._rest_step, then the brakes) when the swing rate first passes a share of the
plan's peak swing rate (0.5, 0.7, 0.9, 0.97 and its peak itself). From /joint_states: the
time from the stop call to rest (every joint under 0.01 rad/s) and until no more commands
(the brakes), the swing angle and the distance the bucket's farthest point travelled after
the call. All figures in sim time.
"""
import argparse
import json
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import threading
import time

from excavator_common.spin import background_node
from excavator_common.timeutil import stamp_s
from excavator_description.collision import MachineCollision
from excavator_interfaces.srv import LearnFromBag, PlanLoad
import numpy as np
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

ROOT = Path(__file__).resolve().parent.parent
GOAL = [0.9, 5.3, 4.76, 0.6]       # the default truck's (x 1.0, y 6.0) dump goal, about
SHARES = (0.5, 0.7, 0.9, 0.97, 'peak')


class Watch:
    def __init__(self, node):
        self.lock = threading.Lock()
        self.t, self.q, self.qd, self.cmd = [], [], [], []
        self.now = 0.0
        node.create_subscription(JointState, '/joint_states', self._js, 50)
        node.create_subscription(Float64MultiArray, '/effort_controller/commands',
                                 self._cmd, 50)
        node.create_subscription(Clock, '/clock', self._clock, 10)

    def _clock(self, msg):
        self.now = stamp_s(msg.clock)

    def _js(self, msg):
        with self.lock:
            self.t.append(stamp_s(msg.header.stamp))
            self.q.append(list(msg.position[:4]))
            self.qd.append(list(msg.velocity[:4]))

    def _cmd(self, msg):
        with self.lock:
            self.cmd.append(self.now)

    def arrays(self):
        with self.lock:
            return np.array(self.t), np.array(self.q), np.array(self.qd), np.array(self.cmd)

    def clear(self):
        with self.lock:
            self.t, self.q, self.qd, self.cmd = [], [], [], []


def wait(cond, timeout, what):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return
        time.sleep(0.01)
    raise TimeoutError(f'no {what} within {timeout} s')


def one_stop(node, watch, share, mc):
    reset = node.create_client(Trigger, '/mujoco_sim/reset')
    plan = node.create_client(PlanLoad, '/dmp_planner/plan_load')
    stop = node.create_client(Trigger, '/control/stop')
    for c in (reset, plan, stop):
        assert c.wait_for_service(timeout_sec=60.0)
    assert reset.call(Trigger.Request(), 30.0).success
    t0 = watch.now
    wait(lambda: watch.now > t0 + 1.0, 60.0, 'sim time after the reset')
    watch.clear()
    req = PlanLoad.Request(primitive='load_left', use_goal=True, goal=GOAL, execute=True,
                           timing=PlanLoad.Request.TIMING_OPTIMAL)
    res = plan.call(req, 30.0)
    assert res.success, res.message
    traj = res.trajectory
    pos = np.asarray(traj.positions).reshape(-1, 4)
    tt = np.asarray(traj.time_from_start)
    swing = np.unwrap(np.arctan2(pos[:, 1], pos[:, 0]))
    peak = float(np.max(np.abs(np.gradient(swing, tt))))
    last = [0.0]

    def due():
        t, q, qd, _ = watch.arrays()
        if len(qd) < 3:
            return False
        rate = abs(qd[-1, 0])
        if share == 'peak':
            # The peak itself: the swing rate has begun to fall from above 0.9 of the peak.
            falling = rate < last[0] and last[0] > 0.9 * peak
            last[0] = rate
            return falling
        return rate >= share * peak
    wait(due, 120.0, f'a swing at {share} of the peak {peak:.3f} rad/s')
    t_call = watch.now
    answer = stop.call(Trigger.Request(), 10.0)
    assert answer.success, answer.message
    wait(lambda: watch.now > t_call + 3.0, 60.0, 'sim time after the stop')
    t, q, qd, cmd = watch.arrays()
    after = t >= t_call
    rate0 = float(np.abs(qd[after][0, 0]))
    rest = np.all(np.abs(qd) < 0.01, axis=1) & after
    t_rest = float(t[np.argmax(rest)]) if rest.any() else math.nan
    t_cmd = float(cmd.max()) if len(cmd) else math.nan
    q_after = q[after]
    sp = mc.spheres(q_after)                   # (N, M, 3)
    travel = np.linalg.norm(np.diff(sp, axis=0), axis=2).sum(axis=0)   # per sphere
    return {'share': share, 'peak_swing_rate': peak, 'swing_rate_at_stop': rate0,
            'time_to_rest_s': t_rest - t_call, 'time_to_last_command_s': t_cmd - t_call,
            'swing_after_stop_rad': float(abs(q_after[-1, 0] - q_after[0, 0])),
            'farthest_point_travel_m': float(travel.max())}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--stops', type=int, default=len(SHARES))
    ap.add_argument('--out', default=str(ROOT / 'runs' / 'bench_stop.json'))
    args = ap.parse_args()
    env = dict(os.environ)
    library = tempfile.mkdtemp(prefix='bench_stop_')
    procs = [subprocess.Popen(['bash', str(ROOT / 'scripts' / s)] + a, env=env,
                              start_new_session=True, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
             for s, a in (('start_sim.sh', []), ('start_control.sh', []),
                          ('start_planner.sh', ['--library', library]))]
    rows = []
    try:
        with background_node('bench_stop') as node:
            learn = node.create_client(LearnFromBag, '/dmp_planner/learn_from_bag')
            assert learn.wait_for_service(timeout_sec=60.0), 'the planner did not start'
            res = learn.call(LearnFromBag.Request(
                bag_path=str(ROOT / 'bags' / 'demo_load_left'), name='load_left'), 60.0)
            assert res.success, res.message
            watch = Watch(node)
            mc = MachineCollision()
            for i in range(args.stops):
                row = one_stop(node, watch, SHARES[i % len(SHARES)], mc)
                rows.append(row)
                print(json.dumps(row), flush=True)
    finally:
        for p in procs:
            try:
                os.killpg(p.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
        for p in procs:
            p.wait(timeout=30)
    worst = {k: max(r[k] for r in rows) for k in ('time_to_rest_s', 'time_to_last_command_s',
                                                  'swing_after_stop_rad',
                                                  'farthest_point_travel_m')}
    print('worst:', json.dumps(worst))
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps({'stops': rows, 'worst': worst}, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
