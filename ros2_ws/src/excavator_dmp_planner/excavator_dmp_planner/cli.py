"""Call the planner's services from a shell (the project's `ros2 service call`).

    plan_load [--primitive NAME] [--start X Y Z Q] [--goal X Y Z Q] [--execute]
              [--timing demonstration|optimal] [--json FILE]
    learn BAG NAME [--topic /joint_states]
    list_primitives

Exit status 0 when the service answered success, 1 when it refused (its message is printed),
2 when it could not be reached.
"""
import argparse
import json
import os
import sys

from excavator_common.spin import background_node
from excavator_interfaces.srv import LearnFromBag, ListPrimitives, PlanLoad
import numpy as np


def _call(srv_type, name: str, request, timeout: float):
    """Call a service with an executor spinning in the background (0.5 ms round trips)."""
    with background_node('planner_cli') as node:
        client = node.create_client(srv_type, name)
        if not client.wait_for_service(timeout_sec=timeout):
            print(f'{name} is not available after {timeout:.0f} s: is scripts/start_planner.sh '
                  'running on this ROS_DOMAIN_ID?', file=sys.stderr)
            return None
        result = client.call(request, timeout_sec=timeout)
        if result is None:
            print(f'{name} did not answer within {timeout:.0f} s', file=sys.stderr)
        return result


def plan_main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='plan_load.sh', description='Call /dmp_planner/plan_load.')
    ap.add_argument('--primitive', default='', help='library entry; default: by the truck side')
    ap.add_argument('--start', nargs=4, type=float, metavar=('X', 'Y', 'Z', 'Q'),
                    help='start [m, m, m, rad] in base_link; default: the current joints (FK)')
    ap.add_argument('--goal', nargs=4, type=float, metavar=('X', 'Y', 'Z', 'Q'),
                    help='goal [m, m, m, rad] in base_link; default: /truck/load_goal')
    ap.add_argument('--execute', action='store_true', help='hand the plan to control')
    ap.add_argument('--timing', choices=('demonstration', 'optimal'), default='demonstration',
                    help="demonstration: the demonstration's pace (the paper's uniform tau); "
                    'optimal: the fastest timing along the same path within the limits')
    ap.add_argument('--time-scale', type=float, default=0.0, metavar='S',
                    help="demonstration timing: duration over the demonstration's (0: its "
                    'pace; 0.8: 25 %% faster), still slowed down where the limits need it; '
                    'optimal timing: 0, or >= 1 to slow the fastest timing down')
    ap.add_argument('--empty', action='store_true',
                    help='check the efforts with an empty bucket (a return after the dump)')
    ap.add_argument('--json', help='write the answer, the trajectory included, to this file')
    ap.add_argument('--timeout', type=float, default=30.0, help='[s] wall time')
    ns = ap.parse_args(argv)
    timing = (PlanLoad.Request.TIMING_OPTIMAL if ns.timing == 'optimal'
              else PlanLoad.Request.TIMING_DEMONSTRATION)
    req = PlanLoad.Request(primitive=ns.primitive, execute=ns.execute, timing=timing,
                           time_scale=ns.time_scale, bucket_empty=ns.empty)
    if ns.start:
        req.use_start, req.start = True, np.array(ns.start)
    if ns.goal:
        req.use_goal, req.goal = True, np.array(ns.goal)
    res = _call(PlanLoad, '/dmp_planner/plan_load', req, ns.timeout)
    if res is None:
        return 2
    print(('OK: ' if res.success else 'REFUSED: ') + res.message)
    if ns.json:
        t = res.trajectory
        with open(ns.json, 'w') as f:
            json.dump({'success': res.success, 'message': res.message,
                       'primitive': res.primitive, 'goal': list(res.goal),
                       'duration': res.duration, 'duration_bound': res.duration_bound,
                       'time_over_bound': res.time_over_bound,
                       'dims': list(t.dims), 'time_from_start': list(t.time_from_start),
                       'positions': list(t.positions), 'velocities': list(t.velocities),
                       'accelerations': list(t.accelerations)}, f)
    return 0 if res.success else 1


def learn_main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='learn.sh', description='Call /dmp_planner/learn_from_bag.')
    ap.add_argument('bag', help='rosbag2 directory of an operator demonstration')
    ap.add_argument('name', help='library entry to create or replace, e.g. load_left')
    ap.add_argument('--topic', default='', help='joint states topic (default /joint_states)')
    ap.add_argument('--reverse', action='store_true',
                    help='learn the demonstration played backwards (the return from the truck)')
    ap.add_argument('--timeout', type=float, default=60.0, help='[s] wall time')
    ns = ap.parse_args(argv)
    req = LearnFromBag.Request(bag_path=os.path.abspath(ns.bag), name=ns.name, topic=ns.topic,
                               reverse=ns.reverse)
    res = _call(LearnFromBag, '/dmp_planner/learn_from_bag', req, ns.timeout)
    if res is None:
        return 2
    print(('OK: ' if res.success else 'REFUSED: ') + res.message)
    return 0 if res.success else 1


def list_main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='list_primitives', description=__doc__.split('\n')[0])
    ap.add_argument('--timeout', type=float, default=30.0, help='[s] wall time')
    ns = ap.parse_args(argv)
    res = _call(ListPrimitives, '/dmp_planner/list_primitives', ListPrimitives.Request(),
                ns.timeout)
    if res is None:
        return 2
    print(f'{"name":20s} {"tau [s]":>8s} {"fit [mm]":>9s} {"samples":>8s}  sources')
    for i, name in enumerate(res.names):
        print(f'{name:20s} {res.tau[i]:8.2f} {res.fit_rms[i] * 1000:9.2f} '
              f'{res.samples[i]:8d}  {res.sources[i]}')
    return 0
