"""Fit a dig to the cut that fills the bucket: the depth of the learned dig, on the perceived pile
(numpy only).

The dig primitive is learned from one demonstration (bags/demo_dig). A plan starts where the
arm stands, at the entry above the pile's face that the task chose from perception's pile
map, and ends where the load starts. How much it takes into the bucket depends on how deep it
cuts, and the pile is not where or how it was in the demonstration. So the plan's depth is
fitted to the fill asked for (PlanLoad's fill_kg): the z dimension's forcing term is scaled by
a factor k (DMP modulation: f_z -> k f_z; the start, the goal and the x, y, q shapes are kept),
and k is found by bisection so that the predicted fill is fill_kg.

The prediction sweeps the bucket (its cavity's box, as the simulator's soil model and the
machine's description have it) along the planned pivot path over a copy of the perceived pile
(excavator_common.heightfield: the same cut, on what the robot sees), taking what enters
through the mouth up to the heaped capacity. Cells never seen are filled in from their seen
neighbours.
"""
from dataclasses import dataclass
import math
from typing import Callable, Optional, Sequence, Tuple

from excavator_common.heightfield import BUCKET_CUT_BOX, HeightField, inpaint
import numpy as np

TIP = np.array([1.5, 0.0, 0.0])  # [m] the cutting edge's middle in the bucket frame


@dataclass
class PileMapState:
    """Perception's pile map (excavator_interfaces/HeightMap in base_link), as arrays."""

    stamp: float
    x0: float
    y0: float
    resolution: float
    heights: np.ndarray     # (ny, nx) [m] above the ground, NaN: never seen


@dataclass
class DigFit:
    scale: float            # k: the z forcing's factor
    predicted_kg: float     # the fill the plan is predicted to take
    tries: int


def bucket_rotation(x: float, y: float, q: float) -> np.ndarray:
    """The bucket frame in base_link for a pivot at (x, y) and pitch q [rad]: the swing about z
    (towards the pivot), then the pitch about y (positive: x towards -z)."""
    phi = math.atan2(y, x)
    cz, sz = math.cos(phi), math.sin(phi)
    cq, sq = math.cos(q), math.sin(q)
    rz = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cq, 0.0, sq], [0.0, 1.0, 0.0], [-sq, 0.0, cq]])
    return rz @ ry


def field_from_map(pile: PileMapState, density: float) -> HeightField:
    """A HeightField of the map's surface, the cells never seen filled in from their seen
    neighbours (heightfield.inpaint: the pile behind its face is at least about as high)."""
    h = np.maximum(inpaint(pile.heights), 0.0)
    ny, nx = h.shape
    field = HeightField(pile.x0, pile.y0, nx, ny, pile.resolution, density)
    field.mass = h * field.kg_per_m
    return field


def predict_fill(pos: np.ndarray, field: HeightField, capacity: float,
                 box: Sequence[Sequence[float]] = BUCKET_CUT_BOX) -> float:
    """The mass [kg] a bucket moving along pivot poses pos (N, 4: x, y, z [m], q [rad]) takes
    from `field` (which it cuts), up to `capacity` [kg]."""
    taken = 0.0
    prev_tip = None
    for x, y, z, q in pos:
        rot = bucket_rotation(x, y, q)
        pivot = np.array([x, y, z])
        tip = pivot + rot @ TIP
        scoop = 0.0
        if prev_tip is not None:
            v = tip - prev_tip
            n = float(np.linalg.norm(v))
            if n > 1e-9:
                scoop = float(-rot[:, 2] @ v) / n
        prev_tip = tip
        got, _, _ = field.cut(pivot, rot, box, capacity - taken, margin=0.5 * field.cell,
                              scoop=scoop)
        taken += got
    return taken


def fit_depth(predict: Callable[[float], float], fill_kg: float, low: float = 0.2,
              high: float = 2.5, tol_kg: float = 40.0, max_tries: int = 12) -> DigFit:
    """The scale k in [low, high] whose predicted fill (predict(k) [kg], growing with k) is
    fill_kg within tol_kg, by bisection; the nearest end if fill_kg is out of its range."""
    f_lo, f_hi = predict(low), predict(high)
    tries = 2
    if fill_kg <= f_lo:
        return DigFit(low, f_lo, tries)
    if fill_kg >= f_hi:
        return DigFit(high, f_hi, tries)
    best = (abs(f_lo - fill_kg), low, f_lo)
    for _ in range(max_tries):
        mid = 0.5 * (low + high)
        f = predict(mid)
        tries += 1
        if abs(f - fill_kg) < best[0]:
            best = (abs(f - fill_kg), mid, f)
        if abs(f - fill_kg) <= tol_kg:
            break
        if f < fill_kg:
            low = mid
        else:
            high = mid
    return DigFit(best[1], best[2], tries)


def scaled_weights(weights: np.ndarray, dim: int, k: float) -> np.ndarray:
    """A copy of a DMP's weights (n_dims, n_basis) with dimension `dim`'s scaled by k."""
    w = np.array(weights, dtype=float, copy=True)
    w[dim] *= k
    return w


def map_from_msg(msg) -> Optional[PileMapState]:
    """PileMapState of an excavator_interfaces/HeightMap (None if its size is inconsistent)."""
    n = int(msg.width) * int(msg.height)
    if n == 0 or len(msg.heights) != n or not msg.resolution > 0.0:
        return None
    stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
    return PileMapState(stamp, float(msg.origin_x), float(msg.origin_y), float(msg.resolution),
                        np.asarray(msg.heights, dtype=float).reshape(int(msg.height),
                                                                     int(msg.width)))


def surface_at(pile: PileMapState, x: float, y: float) -> Tuple[float, bool]:
    """(height [m], seen) of the map's cell nearest (x, y)."""
    i = int(round((x - pile.x0) / pile.resolution))
    j = int(round((y - pile.y0) / pile.resolution))
    ny, nx = pile.heights.shape
    if 0 <= i < nx and 0 <= j < ny and math.isfinite(pile.heights[j, i]):
        return float(pile.heights[j, i]), True
    return 0.0, False
