"""The run's pictures (no rclpy): planned and executed paths of the bucket pivot.

The GIF of the run is rendered by the simulator's `render_gif` (excavator_sim.render), which
holds the MuJoCo scene; this package does not import the simulator.
"""
import math
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

# The truck's outline in its own frame [m] (scene.xml): bed outer faces and the cab.
BED = ((-2.65, 2.65), (-1.2, 1.2))
CAB = ((2.85, 4.05), (-1.2, 1.2))
BED_TOP = 2.5


def _rect(x_range, y_range, x, y, yaw) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    pts = np.array([[x_range[0], y_range[0]], [x_range[1], y_range[0]],
                    [x_range[1], y_range[1]], [x_range[0], y_range[1]],
                    [x_range[0], y_range[0]]])
    return pts @ np.array([[c, s], [-s, c]]) + [x, y]


def plot_paths(path: Path, plans: Sequence[np.ndarray], executed: np.ndarray,
               truck: Sequence[float], estimate: Optional[Sequence[float]] = None,
               goal: Optional[Sequence[float]] = None, title: str = '') -> Path:
    """Top view and side view (distance from the swing axis against height) of the bucket pivot.

    plans: list of (N, 4) planned x, y, z, q; executed: (M, 4) measured by FK; truck: true
    x, y, yaw; estimate: perceived x, y, yaw.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, (top, side) = plt.subplots(1, 2, figsize=(13, 5.5))
    for i, plan in enumerate(plans):
        label = 'planned' if i == 0 else None
        top.plot(plan[:, 0], plan[:, 1], '--', color='tab:green', lw=1.8, label=label)
        side.plot(np.hypot(plan[:, 0], plan[:, 1]), plan[:, 2], '--', color='tab:green', lw=1.8,
                  label=label)
    if len(executed):
        top.plot(executed[:, 0], executed[:, 1], color='tab:blue', lw=1.2, label='executed')
        side.plot(np.hypot(executed[:, 0], executed[:, 1]), executed[:, 2], color='tab:blue',
                  lw=1.2, label='executed')
    for (xr, yr), color, name in ((BED, 'tab:red', 'truck bed (true)'),
                                  (CAB, 'tab:purple', 'cab')):
        r = _rect(xr, yr, *truck)
        top.fill(r[:, 0], r[:, 1], alpha=0.2, color=color, label=name)
    if estimate is not None and all(map(math.isfinite, estimate)):
        r = _rect(*BED, *estimate)
        top.plot(r[:, 0], r[:, 1], ':', color='k', lw=1.2, label='truck bed (perceived)')
    # Side view: the bed's near and far walls as seen along the swing radius through its centre.
    dist = math.hypot(truck[0], truck[1])
    side.fill_between([dist - 1.2, dist + 1.2], 0, 1.45, color='tab:gray', alpha=0.2)
    for wall in (dist - 1.2, dist + 1.2):
        side.plot([wall, wall], [1.45, BED_TOP], color='tab:red', lw=3)
    side.axhline(0.0, color='k', lw=0.8)
    if goal is not None:
        top.plot(goal[0], goal[1], '*', color='tab:orange', ms=14, label='dump goal')
        side.plot(math.hypot(goal[0], goal[1]), goal[2], '*', color='tab:orange', ms=14)
    top.plot(0, 0, 'ko', label='swing axis')
    top.set(xlabel='x [m] (base_link)', ylabel='y [m]', title='top view', aspect='equal')
    side.set(xlabel='distance from the swing axis [m]', ylabel='z [m]', title='side view')
    side.set_aspect('equal')
    top.grid(alpha=0.3)
    side.grid(alpha=0.3)
    top.legend(loc='best', fontsize=8)
    side.legend(loc='best', fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
