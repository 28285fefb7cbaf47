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

A dig is planned in the frame turned about the swing axis by its start's bearing less its
demonstration's (TurnedDMP): its shape is the demonstration's relative to where it starts (the
drag runs along the ray from the swing axis, as demonstrated), and with no goal given its goal is
where the demonstration's move from its start takes it, turned the same way (turned_goal): the
demonstrated dig moved rigidly to the entry, wherever the face is. In base_link instead, a start on
another bearing makes the DMP's learned y forcing swing the bucket sideways through the soil
(Pastor 2009's forcing is not scaled by the goal's change): 1.2 m of it for an entry 12 deg off
the demonstration's.

A cut too deep stalls. Below the soil is the ground, which is rigid: a bucket planned into it
stops there, against the joints' limits, however hard they push (lowest_points: the fit keeps
the bucket's lowest point above it). And the soil's resistance on the cutting edge (the
fundamental earthmoving equation, excavator_common.heightfield: the same model as the
simulator's, with the site's soil figures) can need more than the joints can give. The same
sweep gives the cut's depth at each pose (cut_efforts): the joints' efforts to hold the arm
against gravity with the bucket's load and to push the edge through the soil, tau = g(q) -
J_tip(q)^T F, quasi-static. The fit keeps them within a share of the effort limits (the
planner's _fit_dig): the deepest cut that does not stall, if the fill asked for needs a deeper
one. The same soil efforts along the timed plan (soil_efforts) go to control as feed-forward.
"""
from dataclasses import dataclass, replace
import math
from typing import Callable, Optional, Sequence, Tuple

from excavator_common.heightfield import (BUCKET_CUT_BOX, BUCKET_EDGE_WIDTH, BUCKET_TIP,
                                          cut_depth, CUT_SECTION, earthmoving_force,
                                          HeightField, inpaint)
import numpy as np

TIP = np.array(BUCKET_TIP)  # [m] the cutting edge's middle in the bucket frame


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
    note: str = ''          # why the scale is not the fill's (the planner: a deeper cut stalls)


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


@dataclass
class Sweep:
    """A bucket's pass along pivot poses over a field (sweep_cut)."""

    taken: float            # [kg] into the bucket, up to the capacity
    depth: np.ndarray       # (N,) [m] the cut's depth at each pose (0: not cutting)
    direction: np.ndarray   # (N, 3) the tip's unit direction of motion (0 where it stands)
    load: np.ndarray        # (N,) [kg] in the bucket at each pose
    speed: Optional[np.ndarray] = None  # (N,) [m/s] the tip's, given the poses' time step


def sweep_cut(pos: np.ndarray, field: HeightField, capacity: float,
              box: Sequence[Sequence[float]] = BUCKET_CUT_BOX,
              dt=None) -> Sweep:
    """The bucket moving along pivot poses pos (N, 4: x, y, z [m], q [rad]) cuts `field`: what
    it takes (up to `capacity` [kg]) and, at each pose, how deep it cuts (on the field as the
    poses before it left it, as the simulator's resistance reads it); with the poses' time step
    dt [s] (one for all, or (N,): dt[k] from pose k - 1 to k), also the tip's speed at each."""
    n = len(pos)
    depth, load = np.zeros(n), np.zeros(n)
    dirs = np.zeros((n, 3))
    speed = None if dt is None else np.zeros(n)
    steps = None if dt is None else np.broadcast_to(np.asarray(dt, dtype=float), (n,))
    taken = 0.0
    prev_tip = None
    for k, (x, y, z, q) in enumerate(pos):
        rot = bucket_rotation(x, y, q)
        pivot = np.array([x, y, z])
        tip = pivot + rot @ TIP
        scoop = 0.0
        if prev_tip is not None:
            v = tip - prev_tip
            d = float(np.linalg.norm(v))
            if speed is not None and steps[k] > 0.0:
                speed[k] = d / steps[k]
            if d > 1e-9:
                dirs[k] = v / d
                scoop = float(-rot[:, 2] @ dirs[k])
                depth[k] = cut_depth(field, pivot, rot, tip, dirs[k])
        prev_tip = tip
        got, _, _ = field.cut(pivot, rot, box, capacity - taken, margin=0.5 * field.cell,
                              scoop=scoop)
        taken += got
        load[k] = taken
    return Sweep(taken, depth, dirs, load, speed)


def lowest_points(pos: np.ndarray) -> np.ndarray:
    """(N,) [m] the bucket's lowest point (its box's section, which holds the bucket's
    plates) at pivot poses pos (N, 4: x, y, z [m], q [rad]); the ground is at 0. The soil is
    dug down to the ground, not through it: the ground is rigid, and a bucket planned into it
    stalls there whatever the joints push."""
    pos = np.asarray(pos, dtype=float)
    q = pos[:, 3]
    # The bucket frame's z row (bucket_rotation): a corner (x, 0, z) is at pivot_z
    # - x sin(q) + z cos(q); the swing does not change heights.
    x, z = CUT_SECTION[None, :, 0], CUT_SECTION[None, :, 2]
    z = -np.sin(q)[:, None] * x + np.cos(q)[:, None] * z
    return pos[:, 2] + z.min(axis=1)


def predict_fill(pos: np.ndarray, field: HeightField, capacity: float,
                 box: Sequence[Sequence[float]] = BUCKET_CUT_BOX) -> float:
    """The mass [kg] a bucket moving along pivot poses pos (N, 4: x, y, z [m], q [rad]) takes
    from `field` (which it cuts), up to `capacity` [kg]."""
    return sweep_cut(pos, field, capacity, box).taken


@dataclass
class SoilFigures:
    """The site's soil for the earthmoving equation (a survey's figures)."""

    density: float = 1600.0     # [kg/m^3] bulk
    n_gamma: float = 8.0        # the equation's weight factor
    cohesion: float = 0.0       # [Pa]
    n_c: float = 0.0            # the cohesion's factor
    # [m/s] the resistance grows with the edge's speed up to full at this one: the soil at rest
    # pushes back only as hard as it is pushed, so a tip that barely moves (where the drag turns
    # into the lift) meets little of it, whichever way it creeps
    resistance_speed: float = 0.05


def tip_jacobians(fk_batch: Callable[[np.ndarray], np.ndarray], Q: np.ndarray,
                  h: float = 1e-6) -> np.ndarray:
    """(N, 3, 4) d tip / d joints [m/rad] at joint positions Q (N, 4), by central differences of
    the tip's position from fk_batch (joints -> pivot poses x, y, z, q)."""
    def tips(Qa: np.ndarray) -> np.ndarray:
        P = fk_batch(Qa)
        phi = np.arctan2(P[:, 1], P[:, 0])
        c = np.cos(P[:, 3])
        return P[:, :3] + TIP[0] * np.stack([c * np.cos(phi), c * np.sin(phi),
                                             -np.sin(P[:, 3])], axis=1)
    out = np.empty((len(Q), 3, 4))
    for j in range(4):
        dq = np.zeros(4)
        dq[j] = h
        out[:, :, j] = (tips(Q + dq) - tips(Q - dq)) / (2.0 * h)
    return out


def cut_efforts(sweep: Sweep, Q: np.ndarray, soil: SoilFigures,
                fk_batch: Callable[[np.ndarray], np.ndarray],
                gravity: Callable[[np.ndarray, float], np.ndarray],
                g: float = 9.81) -> np.ndarray:
    """(N, 4) [N m] the joints' efforts along the sweep at joint positions Q (N, 4), quasi-
    static: gravity(Q, payload_kg) with the bucket's final load (the most it holds) less
    J_tip^T F, F the earthmoving equation's force against the tip's motion, ramped up with the
    tip's speed to full at soil.resistance_speed (where the sweep has its speeds)."""
    return np.array(gravity(Q, float(sweep.taken)), dtype=float) + \
        soil_efforts(sweep, Q, soil, fk_batch, g)


def soil_efforts(sweep: Sweep, Q: np.ndarray, soil: SoilFigures,
                 fk_batch: Callable[[np.ndarray], np.ndarray], g: float = 9.81) -> np.ndarray:
    """(N, 4) [N m] the joints' efforts that push the edge through the soil along the sweep
    at joint positions Q (N, 4): -J_tip^T F, F the earthmoving equation's force against the
    tip's motion, ramped up with the tip's speed to full at soil.resistance_speed (where the
    sweep has its speeds). The dig's feed-forward on top of the controller's model."""
    f = np.array([earthmoving_force(d, BUCKET_EDGE_WIDTH, soil.density, soil.n_gamma,
                                    soil.cohesion, soil.n_c, g) for d in sweep.depth])
    if sweep.speed is not None and soil.resistance_speed > 0.0:
        f *= np.minimum(1.0, sweep.speed / soil.resistance_speed)
    tau = np.zeros((len(sweep.depth), 4))
    cutting = f > 0.0
    if cutting.any():
        force = -f[cutting, None] * sweep.direction[cutting]
        jac = tip_jacobians(fk_batch, Q[cutting])
        tau[cutting] = -np.einsum('nij,ni->nj', jac, force)
    return tau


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


def bearing(pose: Sequence[float]) -> float:
    """The bearing [rad] of a pose's x, y from the swing axis."""
    return math.atan2(pose[1], pose[0])


def turn_xy(rows: np.ndarray, angle: float) -> np.ndarray:
    """A copy of rows (..., 4+) with x, y turned by angle [rad] about the z axis."""
    out = np.array(rows, dtype=float, copy=True)
    c, s = math.cos(angle), math.sin(angle)
    x, y = out[..., 0].copy(), out[..., 1].copy()
    out[..., 0], out[..., 1] = c * x - s * y, s * x + c * y
    return out


def turned_goal(dmp, start: Sequence[float]) -> np.ndarray:
    """The dig's goal for a start: the demonstration's move from its start to its goal (x, y, z),
    turned about the swing axis by the start's bearing less the demonstration's start's, added
    to the start; the goal's pitch is the demonstration's. A DMP's path is then the
    demonstration's moved rigidly (Pastor 2009's system is invariant to a translation of start
    and goal together, and to a turn of x and y together)."""
    start = np.asarray(start, dtype=float)
    move = turn_xy(np.asarray(dmp.g, dtype=float) - np.asarray(dmp.x0, dtype=float),
                   bearing(start) - bearing(dmp.x0))
    goal = start + move
    goal[3] = float(dmp.g[3])
    return goal


class TurnedDMP:
    """A DMP planned in a frame turned by `angle` [rad] about the swing axis from base_link: the
    start and the goal are turned into it (by -angle), the plan's x, y back. Everything else is
    the DMP's."""

    def __init__(self, dmp, angle: float):
        self.dmp, self.angle = dmp, float(angle)

    def __getattr__(self, name):
        return getattr(self.dmp, name)

    def plan(self, x0, g, **kwargs):
        a = self.angle
        p = self.dmp.plan(turn_xy(x0, -a), turn_xy(g, -a), **kwargs)
        return replace(p, pos=turn_xy(p.pos, a), vel=turn_xy(p.vel, a), acc=turn_xy(p.acc, a),
                       x0=np.asarray(x0, dtype=float), g=np.asarray(g, dtype=float))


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
