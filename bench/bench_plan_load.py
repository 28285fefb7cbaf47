#!/usr/bin/env python3
"""Round trip of /dmp_planner/plan_load from another process over DDS, p50 and p99.

    python bench/bench_plan_load.py [--calls 500] [--timing optimal|demonstration|both]
                                    [--busy N] [--clients K]

Starts scripts/start_sim.sh (physics only, for /clock and /joint_states) and
scripts/start_planner.sh with a library learned from the synthetic demonstration bag, then calls
plan_load from this process with an executor spinning in a background thread and
client.call(). Each call plans a full truck load with a full bucket to a new random goal, checks
it with the IK against reach and joint limits, times it (the optimal timing: TOPP-RA within the
joint speed, acceleration and RNEA effort limits, and the bound without margins; the
demonstration's: the DMP's tau, slowed down until within the speed and effort limits, and the
bound) and returns the whole trajectory. The same plans are also timed in-process
(Planner.plan, no DDS) for comparison.

With --clients K, K client processes (each a node of its own) call plan_load at once, each
back to back, `--calls` calls each (optimal timing, random goals of its own), from a common
start: every call's answer or error (no answer within 10 s, or success false), and the round
trips' p50 and p99 over all clients and per client, with the calls answered a second.
"""
import argparse
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time

from excavator_common.spin import background_node
from excavator_dmp_planner.demo import LOADING_START
from excavator_dmp_planner.planner import Planner, TIMINGS
from excavator_dmp_planner.synthetic_bag import demo_joints, write_bag
from excavator_interfaces.srv import LearnFromBag, ListPrimitives, PlanLoad
import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def _measure(node, calls: int, bag: Path, tmp: Path, timing: int):
    """plan_load round trips over DDS, and the same plans in-process, in seconds."""
    learn = node.create_client(LearnFromBag, '/dmp_planner/learn_from_bag')
    assert learn.wait_for_service(timeout_sec=60.0), 'the planner did not start'
    res = learn.call(LearnFromBag.Request(bag_path=str(bag), name='load_left'), 60.0)
    assert res.success, res.message
    client = node.create_client(PlanLoad, '/dmp_planner/plan_load')
    client.wait_for_service(timeout_sec=10.0)
    goals = _goals(calls, 0)
    times, points = [], []
    for i in range(calls + 20):
        req = PlanLoad.Request(primitive='load_left', use_start=True,
                               start=np.asarray(LOADING_START, dtype=float), use_goal=True,
                               goal=goals[i % calls], timing=timing)
        t0 = time.perf_counter()
        out = client.call(req, timeout_sec=10.0)
        dt = time.perf_counter() - t0
        assert out is not None and out.success, out.message if out else 'no answer'
        if i >= 20:  # warm-up
            times.append(dt)
            points.append(len(out.trajectory.time_from_start))
    planner = Planner(str(tmp / 'library'))
    local = []
    for g in goals[:100]:
        t0 = time.perf_counter()
        assert planner.plan('load_left', LOADING_START, g, timing=TIMINGS[timing]).success
        local.append(time.perf_counter() - t0)
    return times, points, local


def _goals(calls: int, seed: int):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(0.5, 2.5, calls), rng.uniform(4.5, 6.5, calls),
                            rng.uniform(4.0, 4.8, calls), rng.uniform(1.0, 1.4, calls)])


def _client_worker(domain: int, calls: int, seed: int, start_at: float) -> None:
    """One of --clients: its round trips [s] and errors, as JSON on stdout."""
    with background_node(f'bench_plan_client_{seed}', domain_id=domain) as node:
        client = node.create_client(PlanLoad, '/dmp_planner/plan_load')
        if not client.wait_for_service(timeout_sec=60.0):
            print(json.dumps({'times': [], 'errors': ['plan_load not found in 60 s']}))
            return
        goals = _goals(calls, seed)
        time.sleep(max(0.0, start_at - time.time()))
        times, errors = [], []
        for g in goals:
            req = PlanLoad.Request(primitive='load_left', use_start=True,
                                   start=np.asarray(LOADING_START, dtype=float), use_goal=True,
                                   goal=g, timing=TIMINGS.index('optimal'))
            t0 = time.perf_counter()
            out = client.call(req, timeout_sec=10.0)
            dt = time.perf_counter() - t0
            if out is None:
                errors.append('no answer in 10 s')
            elif not out.success:
                errors.append(out.message)
            else:
                times.append(dt)
        print(json.dumps({'times': times, 'errors': errors, 'began': start_at,
                          'ended': time.time()}))


def _clients(clients: int, calls: int, domain: int):
    """K client processes from a common start: their results, and the span [s]."""
    start_at = time.time() + 10.0 + clients   # every client discovered and ready by then
    workers = [subprocess.Popen([sys.executable, __file__, '--worker', str(domain),
                                 '--calls', str(calls), '--seed', str(k),
                                 '--start-at', repr(start_at)],
                                stdout=subprocess.PIPE, text=True) for k in range(clients)]
    results = []
    for w in workers:
        out, _ = w.communicate(timeout=600)
        results.append(json.loads(out.strip().splitlines()[-1]))
    return results, max(r.get('ended', start_at) for r in results) - start_at


def _concurrent(node, clients: int, calls: int, bag: Path, domain: int):
    """One client process alone (the peer), then K at once; rows of the table, and lines."""
    learn = node.create_client(LearnFromBag, '/dmp_planner/learn_from_bag')
    assert learn.wait_for_service(timeout_sec=60.0), 'the planner did not start'
    res = learn.call(LearnFromBag.Request(bag_path=str(bag), name='load_left'), 60.0)
    assert res.success, res.message
    rows, lines = [], []
    for k in sorted({1, clients}):
        results, span = _clients(k, calls, domain)
        every = [t for r in results for t in r['times']]
        errors = [e for r in results for e in r['errors']]
        rows.append(_row(f'plan_load over DDS, {k} client{"s" * (k > 1)} at once, all calls '
                         f'({len(every)} answered, {len(errors)} errors)', every))
        if k > 1:
            rows += [_row(f'... client {j}', r['times'])
                     for j, r in enumerate(results) if r['times']]
        lines.append(f'{k} client{"s" * (k > 1)} x {calls} calls: {len(every)} answered, '
                     f'{len(errors)} errors ({"; ".join(sorted(set(errors))[:3]) or "none"}); '
                     f'{len(every) / span:.1f} answered a second over {span:.1f} s')
    return rows, '\n'.join(lines)


def _empty_round_trips(node, calls: int):
    """list_primitives round trips: what DDS and the executors alone cost, in seconds."""
    client = node.create_client(ListPrimitives, '/dmp_planner/list_primitives')
    client.wait_for_service(timeout_sec=10.0)
    out = []
    for i in range(calls + 20):
        t0 = time.perf_counter()
        assert client.call(ListPrimitives.Request(), timeout_sec=10.0) is not None
        if i >= 20:
            out.append(time.perf_counter() - t0)
    return out


def _row(name: str, seconds) -> str:
    ms = np.array(seconds) * 1e3
    return (f'| {name} | {np.percentile(ms, 50):.2f} | {np.percentile(ms, 99):.2f} | '
            f'{ms.max():.2f} |')


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--calls', type=int, default=500)
    ap.add_argument('--timing', choices=('optimal', 'demonstration', 'both'), default='both')
    ap.add_argument('--busy', type=int, default=0, metavar='N',
                    help='run N busy loops (one process each) beside the measurement')
    ap.add_argument('--clients', type=int, default=0, metavar='K',
                    help='K client processes calling plan_load at once (--calls each)')
    ap.add_argument('--worker', type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument('--seed', type=int, default=0, help=argparse.SUPPRESS)
    ap.add_argument('--start-at', type=float, default=0.0, help=argparse.SUPPRESS)
    ns = ap.parse_args()
    if ns.worker is not None:
        _client_worker(ns.worker, ns.calls, ns.seed, ns.start_at)
        return
    tmp = Path(tempfile.mkdtemp(prefix='bench_plan_'))
    t, joints, _ = demo_joints()
    bag = write_bag(str(tmp / 'demo'), t, joints)
    domain = 160 + os.getpid() % 40
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    procs = [subprocess.Popen([str(ROOT / 'scripts' / s)] + a, env=env, start_new_session=True,
                              stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
             for s, a in (('start_sim.sh', ['--no-stereo', '--no-lasers']),
                          ('start_planner.sh', ['--library', str(tmp / 'library')]))]
    busy = [subprocess.Popen([sys.executable, '-c', 'while True: pass'])
            for _ in range(ns.busy)]
    timings = [1, 0] if ns.timing == 'both' else [TIMINGS.index(ns.timing)]
    rows = []
    summary = ''
    try:
        with background_node('bench_plan_load', domain_id=domain) as node:
            if ns.clients > 0:
                rows, summary = _concurrent(node, ns.clients, ns.calls, bag, domain)
                timings = []
            for timing in timings:
                times, points, local = _measure(node, ns.calls, bag, tmp, timing)
                rows.append(_row(f'plan_load over DDS, {TIMINGS[timing]} timing '
                                 f'({int(np.median(points))} points)', times))
                rows.append(_row(f'Planner.plan in-process, {TIMINGS[timing]} timing', local))
            if not ns.clients:
                rows.append(_row('list_primitives over DDS (an empty round trip)',
                                 _empty_round_trips(node, ns.calls)))
    finally:
        for p in busy:
            p.kill()
        for p in procs:
            p.send_signal(signal.SIGTERM)
        for p in procs:
            p.wait(30)
    each = (f'{ns.calls} calls a client, no warm-up' if ns.clients else
            f'{ns.calls} calls each after 20 warm-up')
    print(f'machine: {os.cpu_count()} cores, {ns.busy} busy loops beside; {each}; load average '
          + ' '.join(f'{v:.2f}' for v in os.getloadavg()))
    print('\n| measure | p50 [ms] | p99 [ms] | max [ms] |\n|---|---:|---:|---:|')
    print('\n'.join(rows))
    if summary:
        print('\n' + summary)
    sys.stdout.flush()


if __name__ == '__main__':
    main()
