"""N autonomous loads with random obstacles: poles, low objects, a person walking, a blocked
swing (scenarios.py), with a table.

    evaluate_obstacles [--n 30] [--seed S] --out DIR --library DIR

The graph must be running (scripts/evaluate_obstacles.sh starts it). For each load: the sim is
reset, the truck put at a random pose (as evaluate.py does), the scenario's cylinders placed with
/mujoco_sim/set_obstacles, and once perception reports as many obstacles (for a blocked swing:
some), one LoadTruck goal of one pass runs. The sim's ground truth (/sim/clearance) gives the
least machine-to-obstacle distance and the contacts with obstacles and the truck.

Where a clear path exists: the planner (excavator_dmp_planner.Planner, in this process) is asked,
with the true obstacles and the true truck, for the load and the return from the start pose;
if both plan, a path exists (for a person: always, it walks on). That oracle is this project's
planner itself: the figure says that the graph, on what its sensors see, does as well as its
planner does on the truth.
"""
import argparse
import json
from pathlib import Path
import sys
import time

from excavator_description.collision import Cylinder
from excavator_dmp_planner.planner import LoadGoalState, Planner
from excavator_interfaces.msg import Obstacles
from excavator_interfaces.srv import SetObstacles
from excavator_perception.goal import GoalPlanner
import numpy as np

from .evaluate import load_runner, progress, random_truck, seeded
from .scenarios import draw, KINDS

START = np.array([0.0, -0.60, 1.50, 2.20])   # the simulator's start joints [rad]
RETURN_PITCH = 2.2


def clear_path_exists(planner: Planner, goals: GoalPlanner, truck, sc) -> bool:
    """The oracle: does this planner find the load and the return with the true obstacles and
    the true truck?"""
    if sc.kind == 'person':
        return True
    goal, _ = goals.plan(truck[0], truck[1], truck[2], goals.truck.wall_top)
    if goal is None:
        return False
    obstacles = [Cylinder(f'obstacle {i}', sc.x[i], sc.y[i], sc.radius[i], sc.height[i])
                 for i in range(sc.count)]
    seen = LoadGoalState(goal.goal, goal.side, 0.0, (truck[0], truck[1], truck[2],
                                                     goals.truck.wall_top))
    load = planner.plan('', joints=START, goal=goal.goal, load_goal=seen, timing='optimal',
                        obstacles=obstacles)
    if not load.success:
        return False
    home = planner.kin.fk(START)
    back = planner.plan(f'return_{goal.side}', joints=goal.joints,
                        goal=list(home[:3]) + [RETURN_PITCH], load_goal=seen,
                        timing='optimal', payload_kg=0.0, obstacles=obstacles)
    return back.success


def write_report(out: Path, rows, seed: int, wall: float) -> str:
    n = len(rows)
    clear = [r for r in rows if r['clear_path']]
    done_clear = [r for r in clear if r['success']]
    contacts = sum(r['obstacle_contacts'] + r['max_contacts'] for r in rows)
    others = [r for r in rows if not r['success']]
    explained = [r for r in others if r['message']]
    lines = [f'# Obstacle evaluation: {n} loads, seed {seed}', '',
             f'- contacts with obstacles or the truck: {contacts} (in {n} loads)',
             f'- where a clear path exists (the planner on the truth): {len(done_clear)}/'
             f'{len(clear)} loads completed '
             f'({100.0 * len(done_clear) / max(1, len(clear)):.0f} %)',
             f'- every other load refused or stopped with a message: {len(explained)}/'
             f'{len(others)}',
             f'- protective stops: {sum(r["protective_stops"] for r in rows)}; wall time '
             f'{wall / 60:.1f} min', '',
             '| # | scenario | n | clear path | ok | least clearance to obstacles [m] | to truck '
             '[m] | contacts | protective stops | cycle [s] | message |',
             '|---|---|---:|---|---|---:|---:|---:|---:|---:|---|']
    for i, r in enumerate(rows):
        lines.append(
            f'| {r.get("load", i)} | {r["scenario"]["kind"]} | {len(r["scenario"]["x"])} | '
            f'{"yes" if r["clear_path"] else "no"} | {"yes" if r["success"] else "no"} | '
            f'{r["least_obstacle_clearance"]:.2f} | {r["least_clearance"]:.2f} | '
            f'{r["obstacle_contacts"] + r["max_contacts"]} | {r["protective_stops"]} | '
            f'{r["cycle_time_s"]:.2f} | {r["message"][:160]} |')
    lines += ['', '| kind | loads | completed | refused or stopped | contacts |',
              '|---|---:|---:|---:|---:|']
    for kind in KINDS:
        k = [r for r in rows if r['scenario']['kind'] == kind]
        lines.append(f'| {kind} | {len(k)} | {sum(r["success"] for r in k)} | '
                     f'{sum(not r["success"] for r in k)} | '
                     f'{sum(r["obstacle_contacts"] + r["max_contacts"] for r in k)} |')
    text = '\n'.join(lines) + '\n'
    (out / 'evaluation_obstacles.md').write_text(text)
    (out / 'evaluation_obstacles.json').write_text(json.dumps({'seed': seed, 'loads': rows},
                                                              indent=1, default=float))
    return text


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--n', type=int, default=30, help='number of loads')
    ap.add_argument('--seed', type=int, default=None, help='default: from the clock, printed')
    ap.add_argument('--out', required=True, help='output folder')
    ap.add_argument('--library', required=True, help="the planner's library (the oracle's)")
    ap.add_argument('--only', default='',
                    help='run only these loads of the seed (0-based, comma-separated): the '
                    'same trucks and scenarios as in the whole run')
    ns = ap.parse_args(argv)
    try:
        only = {int(k) for k in ns.only.split(',') if k.strip()}
    except ValueError:
        ap.error(f'--only takes load numbers separated by commas, got {ns.only!r}')
    seed, rng = seeded(ns.seed, 'evaluate_obstacles', len(only) or ns.n)
    out = Path(ns.out)
    out.mkdir(parents=True, exist_ok=True)
    goals = GoalPlanner()
    rows = []
    wall0 = time.monotonic()
    with load_runner('obstacle_evaluation') as (node, runner):
        oracle = Planner(ns.library)
        seen = {'n': 0, 'stamp': -1.0}

        def on_obstacles(msg):
            seen['n'], seen['stamp'] = len(msg.x), msg.header.stamp.sec + 1e-9 * \
                msg.header.stamp.nanosec
        node.create_subscription(Obstacles, '/perception/obstacles', on_obstacles, 10)
        for i in range(max(only) + 1 if only else ns.n):
            truck = random_truck(rng)
            sc = draw(rng, KINDS[i % len(KINDS)], truck)
            if only and i not in only:
                continue
            runner.reset(truck)
            req = SetObstacles.Request(x=sc.x, y=sc.y, radius=sc.radius, height=sc.height,
                                       vx=sc.vx, vy=sc.vy)
            res = runner.call(SetObstacles, '/mujoco_sim/set_obstacles', req)
            if not res.success:
                raise RuntimeError(f'set_obstacles refused: {res.message}')
            # Perception sees them (a person may still be out of the lasers' view).
            t0 = runner.sim_now()
            want = 0 if sc.kind == 'person' else 1
            runner.wait_sim(lambda: seen['stamp'] > t0 + 0.5 and seen['n'] >= want, 10.0)
            m = runner.run()
            row = m.to_dict()
            row.update(load=i, scenario=sc.to_dict(), truck_true=list(truck),
                       clear_path=clear_path_exists(oracle, goals, truck, sc),
                       message=m.task.get('message', '; '.join(m.reasons)))
            rows.append(row)
            print(progress(len(rows), len(only) or ns.n, sum(r['success'] for r in rows)) +
                  f' ({sc.kind}: {"ok" if m.success else row["message"][:100]})', flush=True)
    text = write_report(out, rows, seed, time.monotonic() - wall0)
    print(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
