"""Keep the load in the bucket until it is over the bed: the pitch held along a load's path
(numpy only).

A load primitive's pitch q is learned with its path, from demonstrations that started from
other pitches: from the curled pitch where a dig ends, its q starts to open the bucket on the
way, while the bucket still swings over the ground. The heap above the rim then slides over
the lip and falls short of the truck.

hold_pitch keeps q at the load's start pitch (the bucket curled as the dig left it, which
holds its load) for the part of the path before the bucket is over the bed (its pivot inside
the bed's walls less a margin, and its cutting edge, where the primitive's pitch puts it,
inside them), and then hands q back to the primitive's over a release (a quintic smootherstep
in path time), so that the dump is the primitive's. The x, y, z path is untouched; the planner
checks the changed path for reach and clearance and times it as any other. Its derivatives
along the path are exact (the plan's own, and the smootherstep's).

Measured offline (4 learned digs on the default pile and their loads by load_right to a truck
on the right, under a stiff joint PD): without the hold, 15 particles (16 kg each) came to rest
off the pile's field, 3 by the truck's near wall and 2 under the swing; with it, 10, none by the
truck and 1 under the swing (the others, in both, from the digs' ends).
"""
from dataclasses import replace
import math
from typing import Optional, Sequence, Tuple

import numpy as np

from .dmp import Plan


def lip_points(pos: np.ndarray, tip: Sequence[float]) -> np.ndarray:
    """(N, 2) the cutting edge's x, y in base_link for pivot poses (N, 4) [x, y, z, q]: the
    bucket frame turned about z towards the pivot, pitched by q about y (dig.bucket_rotation),
    the edge at `tip` [m] in it."""
    phi = np.arctan2(pos[:, 1], pos[:, 0])
    q = pos[:, 3]
    # x_b = (cos phi cos q, sin phi cos q, -sin q); z_b = (cos phi sin q, sin phi sin q, cos q)
    along = tip[0] * np.cos(q) + tip[2] * np.sin(q)
    return np.stack((pos[:, 0] + along * np.cos(phi) - tip[1] * np.sin(phi),
                     pos[:, 1] + along * np.sin(phi) + tip[1] * np.cos(phi)), axis=1)


def over_bed(xy: np.ndarray, truck: Tuple[float, float, float],
             inside: Tuple[Tuple[float, float], Tuple[float, float]],
             margin: float) -> np.ndarray:
    """(N,) whether points (N, 2) in base_link lie over the bed of the truck at (x, y, yaw),
    `inside` its walls' inner faces in the truck frame, at least `margin` [m] in."""
    x, y, yaw = truck
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = xy[:, 0] - x, xy[:, 1] - y
    lx, ly = c * dx + s * dy, -s * dx + c * dy
    (x0, x1), (y0, y1) = inside
    return ((lx > x0 + margin) & (lx < x1 - margin)
            & (ly > y0 + margin) & (ly < y1 - margin))


def hold_pitch(plan: Plan, truck: Tuple[float, float, float],
               inside: Tuple[Tuple[float, float], Tuple[float, float]],
               tip: Sequence[float], margin: float, release: float
               ) -> Tuple[Plan, Optional[float]]:
    """(the plan with its pitch held, the path time [s] where the hold starts to release), or
    (the plan unchanged, None) when the bucket never gets over the bed or its pitch never
    opens before it does. See the module."""
    if not (margin >= 0.0 and release > 0.0):
        raise ValueError(f'hold_pitch needs margin >= 0 and release > 0 [m, s], got {margin}, '
                         f'{release}')
    pos = plan.pos
    over = (over_bed(pos[:, :2], truck, inside, margin)
            & over_bed(lip_points(pos, tip), truck, inside, 0.0))
    if not over.any():
        return plan, None
    k = int(np.argmax(over))
    q_hold = float(pos[0, 3])
    if k == 0 or np.all(pos[:k, 3] >= q_hold - 1e-9):
        return plan, None
    t = plan.t
    # w: 1 before t_k, 0 after the release; a quintic smootherstep, so that the pitch's first
    # and second derivatives along the path stay continuous.
    u = np.clip((t - t[k]) / release, 0.0, 1.0)
    w = 1.0 - u ** 3 * (10.0 - 15.0 * u + 6.0 * u * u)
    dw = -30.0 * u * u * (1.0 - u) ** 2 / release
    ddw = -60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / (release * release)
    q, dq, ddq = pos[:, 3], plan.vel[:, 3], plan.acc[:, 3]
    gap = q_hold - q
    out = replace(plan, pos=pos.copy(), vel=plan.vel.copy(), acc=plan.acc.copy())
    out.pos[:, 3] = q + w * gap                                 # (1 - w) q + w q_hold
    out.vel[:, 3] = (1.0 - w) * dq + dw * gap
    out.acc[:, 3] = (1.0 - w) * ddq - 2.0 * dw * dq + ddw * gap
    return out, float(t[k])
