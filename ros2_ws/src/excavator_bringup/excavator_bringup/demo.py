"""The main job's client: one load (or the whole truck), with a summary, a plot and a video.

    demo --out DIR [--single-pass | --whole-truck [--target KG]] [--primitive NAME]
         [--demo-left BAG] [--demo-right BAG] [--dig BAG] [--approach BAG] [--no-video]

It expects the graph to be running (scripts/run_demo.sh starts it): the simulator (with the pile
for --whole-truck), perception (and the terrain maps), the planner, control and the task node.
By default (--single-pass, as netns_demo.sh runs it; run_demo.sh always gives its mode, by
default --whole-truck) one goal of one pass from a bucket the simulator filled, as the first
round's main job. With --whole-truck one LoadTruck goal with dig for the truck's rated payload
(truck_run.RATED_PAYLOAD_KG, or --target) and the whole job measured (truck_run.py). It exits
0 only if the job succeeded by the thresholds in --help.
"""
import argparse
import json
import math
import os
from pathlib import Path
import subprocess
import sys
import time

from ament_index_python.packages import get_package_prefix, PackageNotFoundError
from excavator_common.spin import background_node
import numpy as np

from .faults import read_restarts
from .load_run import LoadRunner, RunConfig
from .metrics import pose_error, Thresholds
from .outputs import plot_paths
from .truck_run import RATED_PAYLOAD_KG, summary_dict, summary_lines, TruckRunner


def _root() -> Path:
    return Path(os.environ.get('EXCAVATOR_ROOT', Path(__file__).resolve().parents[4]))


def default_bag(side: str, task: str = 'load') -> Path:
    """The shipped demonstration of a task ('load' or 'return') on a side."""
    root = _root()
    names = (f'demo_load_{side}', f'synthetic_load_{side}') if task == 'load' else \
        (f'demo_return_{side}',)
    for name in names:
        if (root / 'bags' / name / 'metadata.yaml').is_file():
            return root / 'bags' / name
    return root / 'bags' / names[0]


def summary_text(m, wall: float, restarts=None) -> str:
    def f(v, scale=1.0, unit='', digits=2):
        return 'n/a' if v is None or (isinstance(v, float) and math.isnan(v)) \
            else f'{v * scale:.{digits}f}{unit}'
    err = pose_error(m.truck_true, m.truck_estimate)
    lines = [
        f'result            {"SUCCESS" if m.success else "FAILED at " + (m.failed_step or "?")}',
        f'truck true        x {f(m.truck_true[0])} m, y {f(m.truck_true[1])} m, '
        f'yaw {f(m.truck_true[2], 180 / math.pi, " deg", 1)}',
        f'truck estimated   x {f(m.truck_estimate[0])} m, y {f(m.truck_estimate[1])} m, '
        f'yaw {f(m.truck_estimate[2], 180 / math.pi, " deg", 1)}  (error '
        f'{f(err["position"], 100, " cm", 1)}, {f(err["yaw"], 180 / math.pi, " deg", 2)})',
        f'primitive         {m.primitive or "n/a"} (truck on the {m.side or "?"})',
        f'cycle time        {f(m.cycle_time_s, 1, " s")} of sim time (load motion '
        f'{f(m.load_time, 1, " s")}); the limits allow {f(m.cycle_bound_s, 1, " s")} along '
        f'these paths ({f(m.cycle_time_s / m.cycle_bound_s, 1, "x")}); wall time {wall:.0f} s',
        f'tracking          RMS {f(m.tracking_rms, 100, " cm")}, max '
        f'{f(m.tracking_max, 100, " cm")}, pitch RMS {f(m.pitch_rms, 180 / math.pi, " deg")}',
        f'final error       {f(m.final_error, 100, " cm")} (pivot to goal)',
        f'payload           {f(m.delivered, 100, " %", 1)} delivered, '
        f'{f(m.spilled, 100, " %", 1)} spilled',
        f'clearance         bucket-truck {f(m.least_clearance, 1, " m", 3)}, arm-truck '
        f'{f(m.least_arm_clearance, 1, " m", 3)}, contacts {m.max_contacts}',
    ]
    if m.task:
        t = m.task
        lines.append(
            f'autonomy\'s own    passes {t["passes"]}, bed {f(t["bed_mass_kg"], 1, " kg", 0)} '
            f'(estimate), tracking RMS {f(t["tracking_rms"], 100, " cm")}, max '
            f'{f(t["tracking_max"], 100, " cm")}, final {f(t["final_error"], 100, " cm")} '
            "(control's figures, /excavator/load_truck's result)")
    if restarts is not None:
        lines.append('restarts          ' + (', '.join(f'{k} {v}' for k, v in restarts.items())
                                             or 'n/a (no supervisor log folder)'))
    lines += [f'why               {r}' for r in m.reasons]
    return '\n'.join(lines)


def render_gif(out: Path, states) -> None:
    """run.gif through the simulator's render_gif (this package does not import the sim)."""
    try:
        exe = Path(get_package_prefix('excavator_sim')) / 'lib' / 'excavator_sim' / 'render_gif'
    except PackageNotFoundError:
        print('[video] skipped: excavator_sim (render_gif) is not installed', flush=True)
        return
    np.savez_compressed(out / 'states.npz', states=np.vstack(states))
    print(f'[video] rendering {len(states)} frames', flush=True)
    done = subprocess.run([str(exe), str(out / 'states.npz'), str(out / 'run.gif')])
    (out / 'states.npz').unlink()
    if done.returncode:
        print(f'[video] render_gif failed with status {done.returncode}; no run.gif',
              flush=True)


def main(argv=None) -> int:
    th = Thresholds()
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0], epilog=(
        f'Success: delivered >= {th.min_delivered:.0%}, spilled <= {th.max_spilled:.0%}, '
        f'least bucket-truck clearance >= {th.min_clearance} m with {th.max_contacts} contacts, '
        f'final pivot error <= {th.max_final_error * 100:.0f} cm.'))
    ap.add_argument('--out', required=True, help='output folder')
    ap.add_argument('--primitive', default='', help='library entry; default: by the truck side')
    ap.add_argument('--demo-left', type=Path, default=default_bag('left'))
    ap.add_argument('--demo-right', type=Path, default=default_bag('right'))
    ap.add_argument('--return-left', type=Path, default=default_bag('left', 'return'),
                    help='return demonstration (missing: the load one played backwards)')
    ap.add_argument('--return-right', type=Path, default=default_bag('right', 'return'))
    ap.add_argument('--no-video', action='store_true', help='skip the GIF')
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument('--single-pass', action='store_true',
                      help='one load from a bucket the simulator filled (the first round job; '
                      'the default)')
    mode.add_argument('--whole-truck', action='store_true',
                      help='dig, load, dump and return until the truck holds --target')
    ap.add_argument('--dig', type=Path, default=_root() / 'bags' / 'demo_dig',
                    help='the dig demonstration (learned as dig when the library lacks it)')
    ap.add_argument('--approach', type=Path, default=_root() / 'bags' / 'demo_approach',
                    help='the approach demonstration (learned as approach)')
    ap.add_argument('--target', type=float, default=RATED_PAYLOAD_KG,
                    help='[kg] the mass to put in the truck (default its rated payload)')
    ns = ap.parse_args(argv)
    out = Path(ns.out)
    out.mkdir(parents=True, exist_ok=True)
    if ns.whole_truck:
        return whole_truck(ns, out)
    wall0 = time.monotonic()
    # A client of the simulated graph only (it reads the sim's ground truth): sim time.
    with background_node('load_demo', use_sim_time=True) as node:
        runner = LoadRunner(node, RunConfig(record_states=not ns.no_video), th,
                            log=lambda s: print(s, flush=True))
        runner.ensure_library({'left': ns.demo_left, 'right': ns.demo_right},
                              {'left': ns.return_left, 'right': ns.return_right})
        metrics = runner.run(ns.primitive)
        executed, plans = runner.executed_path(), runner.planned_paths()
        with runner.obs.lock:
            states = list(runner.obs.states)
    wall = time.monotonic() - wall0
    # Restarts of the graph's supervised processes (scripts/lib/procs.sh), by name.
    restarts = read_restarts(os.environ.get('PROCS_LOG_DIR'))
    text = summary_text(metrics, wall, restarts)
    (out / 'summary.txt').write_text(text + '\n')
    (out / 'summary.json').write_text(json.dumps(dict(metrics.to_dict(), wall_time=wall,
                                                      restarts=restarts), indent=1))
    if len(executed) or plans:
        plot_paths(out / 'paths.png', plans, executed, metrics.truck_true,
                   metrics.truck_estimate, metrics.goal,
                   title=f'{metrics.primitive or "load"}: planned and executed bucket pivot')
    if states and not ns.no_video:
        render_gif(out, states)
    print('\n' + text, flush=True)
    print(f'\noutputs in {out}: {", ".join(sorted(p.name for p in out.iterdir()))}')
    return 0 if metrics.success else 1


def whole_truck(ns, out: Path) -> int:
    """The whole truck: learn what is missing, one goal with dig, the summary and outputs."""
    wall0 = time.monotonic()
    with background_node('truck_demo', use_sim_time=True) as node:
        runner = TruckRunner(node, RunConfig(record_states=False), Thresholds(),
                             log=lambda s: print(s, flush=True),
                             state_every=0 if ns.no_video else 10)
        runner.ensure_library({'left': ns.demo_left, 'right': ns.demo_right},
                              {'left': ns.return_left, 'right': ns.return_right})
        runner.ensure_dig({'dig': ns.dig, 'approach': ns.approach})
        metrics = runner.run_truck(ns.target)
        executed, plans = runner.executed_path(), runner.planned_paths()
        states = runner.kept_states()
        with runner.obs.lock:
            true = runner.obs.truck_true
        truck = None
        if true is not None:
            p = true.pose
            truck = [p.position.x, p.position.y, 2.0 * math.atan2(p.orientation.z,
                                                                  p.orientation.w)]
    wall = time.monotonic() - wall0
    restarts = read_restarts(os.environ.get('PROCS_LOG_DIR'))
    text = summary_lines(metrics, wall)
    (out / 'summary.txt').write_text(text + '\n')
    (out / 'summary.json').write_text(json.dumps(dict(summary_dict(metrics, wall),
                                                      restarts=restarts), indent=1))
    if (len(executed) or plans) and truck is not None:
        plot_paths(out / 'paths.png', plans, executed, truck, None, None,
                   title='the whole truck: planned and executed bucket pivot')
    if states and not ns.no_video:
        render_gif(out, states)
    print('\n' + text, flush=True)
    print(f'\noutputs in {out}: {", ".join(sorted(p.name for p in out.iterdir()))}')
    return 0 if metrics.success else 1


if __name__ == '__main__':
    sys.exit(main())
