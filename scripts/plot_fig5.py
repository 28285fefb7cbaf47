#!/usr/bin/env python3
"""Reproduce the paper's Fig. 5: one loading primitive generalised to new goals and starts.

Black: the demonstrated loading motion (with --primitive-json, where the file holds no
demo samples, the primitive's reproduction of its demo).  Green: plans to four new goals
from the demo's start.  Blue: the same four goals from a new start.  Writes two PNG files
into --out: fig5_paths.png (top view x-y and 3-D view) and fig5_time.png (x, y, z, q
against time).

Usage: plot_fig5.py [--primitive-json FILE | --synthetic] --out DIR
"""

import argparse
from pathlib import Path
import sys
from typing import List, Sequence, Tuple

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'ros2_ws' / 'src'
                       / 'excavator_dmp_planner'))

from excavator_dmp_planner.demo import preprocess, synthetic_loading_demo  # noqa: E402
from excavator_dmp_planner.dmp import DMP, Plan  # noqa: E402
from excavator_dmp_planner.library import load_primitive  # noqa: E402
import matplotlib  # noqa: E402
matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402, I202
import numpy as np  # noqa: E402

# Goal offsets from the demo's goal and the new start's offset from its start
# (x, y, z [m], q [rad]): a truck parked a little differently, a different dig spot.
GOAL_OFFSETS = np.array([[-0.8, 0.6, -0.4, 0.15], [0.8, 0.4, 0.3, -0.1],
                         [-0.3, -0.8, 0.5, 0.2], [0.6, -0.5, -0.3, -0.15]])
START_OFFSET = np.array([-1.0, 1.0, -0.5, -0.2])
COLOURS = {'demo': 'black', 'demo_start': 'tab:green', 'new_start': 'tab:blue'}


def synthetic_case() -> Tuple[DMP, np.ndarray, np.ndarray, str]:
    """Learn from the synthetic demo; return (dmp, demo t, demo pos, label)."""
    t, y = synthetic_loading_demo(noise_std=0.002, idle_before=0.5, idle_after=0.5)
    demo = preprocess(t, y)
    return DMP.fit([demo]), demo.t, demo.pos, 'demonstration (synthetic, 2 mm noise)'


def json_case(path: Path) -> Tuple[DMP, np.ndarray, np.ndarray, str]:
    """Load a primitive; its reproduction of the demo becomes the black curve."""
    dmp = load_primitive(path)
    plan = dmp.plan(dmp.x0, dmp.g)
    return dmp, plan.t, plan.pos, f'reproduction of the demo ({path.name})'


def offsets_for(n_dims: int, offsets: np.ndarray) -> np.ndarray:
    """Cut or pad the 4-D offsets to a primitive with n_dims dimensions."""
    result = np.zeros(offsets.shape[:-1] + (n_dims,))
    width = min(n_dims, offsets.shape[-1])
    result[..., :width] = offsets[..., :width]
    return result


def make_plans(dmp: DMP) -> Tuple[List[Plan], List[Plan], np.ndarray]:
    """Plan to the new goals from the demo's start and from the new start."""
    goals = dmp.g + offsets_for(dmp.n_dims, GOAL_OFFSETS)
    new_start = dmp.x0 + offsets_for(dmp.n_dims, START_OFFSET)
    from_demo = [dmp.plan(dmp.x0, goal) for goal in goals]
    from_new = [dmp.plan(new_start, goal) for goal in goals]
    return from_demo, from_new, goals


def plot_paths(dmp: DMP, demo_pos: np.ndarray, label: str, from_demo: Sequence[Plan],
               from_new: Sequence[Plan], goals: np.ndarray, out: Path) -> Path:
    """Plot a top view (x-y) and a 3-D view of all paths."""
    fig = plt.figure(figsize=(13, 6))
    top = fig.add_subplot(1, 2, 1)
    space = fig.add_subplot(1, 2, 2, projection='3d')
    curves = [(demo_pos, COLOURS['demo'], 2.5, label)]
    curves += [(p.pos, COLOURS['demo_start'], 1.2, 'new goals, demo start' if i == 0 else None)
               for i, p in enumerate(from_demo)]
    curves += [(p.pos, COLOURS['new_start'], 1.2, 'new goals, new start' if i == 0 else None)
               for i, p in enumerate(from_new)]
    for pos, colour, width, name in curves:
        top.plot(pos[:, 0], pos[:, 1], color=colour, lw=width, label=name)
        space.plot(pos[:, 0], pos[:, 1], pos[:, 2], color=colour, lw=width)
    starts = np.array([from_demo[0].pos[0], from_new[0].pos[0]])
    for axes, cols in ((top, (0, 1)), (space, (0, 1, 2))):
        axes.scatter(*goals[:, cols].T, marker='*', s=120, color='tab:red', label='goals')
        axes.scatter(*starts[:, cols].T, marker='o', s=50, color='k', label='starts')
    top.set(xlabel='x [m]', ylabel='y [m]', title='Top view', aspect='equal')
    top.grid(True, alpha=0.3)
    top.legend(loc='best', fontsize=8)
    space.set(xlabel='x [m]', ylabel='y [m]', zlabel='z [m]', title='3-D view')
    fig.suptitle(f'DMP generalisation of a truck-loading motion (tau = {dmp.tau:.2f} s)')
    fig.tight_layout()
    path = out / 'fig5_paths.png'
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_time(dmp: DMP, demo_t: np.ndarray, demo_pos: np.ndarray, label: str,
              from_demo: Sequence[Plan], from_new: Sequence[Plan], out: Path) -> Path:
    """Plot one panel per dimension against time."""
    units = {'q': 'rad'}
    fig, axes = plt.subplots(dmp.n_dims, 1, figsize=(9, 2.2 * dmp.n_dims), sharex=True)
    axes = np.atleast_1d(axes)
    for d, axis in enumerate(axes):
        axis.plot(demo_t, demo_pos[:, d], color=COLOURS['demo'], lw=2.5, label=label)
        for i, plan in enumerate(from_demo):
            axis.plot(plan.t, plan.pos[:, d], color=COLOURS['demo_start'], lw=1.2,
                      label='new goals, demo start' if i == 0 else None)
        for i, plan in enumerate(from_new):
            axis.plot(plan.t, plan.pos[:, d], color=COLOURS['new_start'], lw=1.2,
                      label='new goals, new start' if i == 0 else None)
        axis.axvline(dmp.tau, color='grey', ls=':', lw=1)
        name = dmp.dims[d]
        axis.set_ylabel(f'{name} [{units.get(name, "m")}]')
        axis.grid(True, alpha=0.3)
    axes[0].legend(loc='best', fontsize=8)
    axes[0].set_title('Plans run until within 1 mm / 1 mrad of the goal and at rest '
                      '(dotted: tau)')
    axes[-1].set_xlabel('t [s]')
    fig.tight_layout()
    path = out / 'fig5_time.png'
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(argv: Sequence[str] = None) -> int:
    """Parse arguments, plan, plot."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    source = parser.add_mutually_exclusive_group()
    source.add_argument('--primitive-json', type=Path, help='a primitive file of the library')
    source.add_argument('--synthetic', action='store_true',
                        help='learn from the synthetic loading demo (the default)')
    parser.add_argument('--out', type=Path, required=True, help='output directory')
    args = parser.parse_args(argv)
    try:
        if args.primitive_json is not None:
            dmp, demo_t, demo_pos, label = json_case(args.primitive_json)
        else:
            dmp, demo_t, demo_pos, label = synthetic_case()
    except ValueError as error:
        print(f'plot_fig5: {error}', file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    from_demo, from_new, goals = make_plans(dmp)
    written = [plot_paths(dmp, demo_pos, label, from_demo, from_new, goals, args.out),
               plot_time(dmp, demo_t, demo_pos, label, from_demo, from_new, args.out)]
    for plan in from_demo + from_new:
        if not plan.reached:
            print(f'plot_fig5: warning: a plan to {plan.g.tolist()} did not converge '
                  f'within {plan.t[-1]:.1f} s', file=sys.stderr)
    for path in written:
        print(path)
    return 0


if __name__ == '__main__':
    sys.exit(main())
