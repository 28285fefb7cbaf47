"""Soil columns on a grid: a height field whose state is mass, and the bucket's cut (numpy only).

A HeightField is a grid of soil columns. Its state is the mass of each column [kg]; a column's
height is its mass over (bulk density x cell area). Every operation moves mass, from one column
to another or across the field's edge to a named account (the bucket), and none creates or
destroys it:

- cut(): the bucket, an oriented box, takes the soil it sweeps. For each column whose vertical
  line crosses the box, the column loses the soil between where the line enters the box and where
  it leaves it (soil above a buried box drops into the space: a 2.5D field holds no cavities).
  The share that enters through the mouth goes into the bucket, up to what it can still take;
  the rest is pushed to the ring of columns just outside the cut (what a bucket moving back
  first, or a full one, bulldozes).
- relax(): a cellular automaton that moves mass downhill between 4-neighbours wherever the slope
  exceeds the angle of repose, as soil_dynamics_cpp (KennyVilella) does for its terrain.
- deposit(): mass spread over the columns within a radius.

The soil's resistance on the cutting edge, after the fundamental earthmoving equation (Reece
1964): earthmoving_force of the cut's depth (cut_depth: the bucket's lowest corner below the
surface just ahead of its tip). The simulator applies it; the planner predicts with it whether a
planned dig stalls against the machine's effort limits.

The simulator's soil (excavator_sim/soil.py) is made of these, and the planner predicts a dig's
fill with the same cut on the height map that perception gives it (a model of the bucket, on
what the robot sees; not the simulator's state). Here, so that a robot without the simulator
has it.
"""
import math
from typing import Optional, Sequence, Tuple

import numpy as np

# The bucket's volume in the bucket frame [m] (excavator_description's excavator.xml: the rear
# plate, the shell, the lip and the side plates): the box that cuts.
BUCKET_CUT_BOX = ((0.02, 1.57), (-0.60, 0.60), (0.0, 0.88))
BUCKET_TIP = (1.5, 0.0, 0.0)   # [m] the cutting edge's middle in the bucket frame
BUCKET_EDGE_WIDTH = 1.2        # [m] the cutting edge
# The corners of the box's section in the bucket's plane (y = 0) [m]: the lowest sets the cut.
CUT_SECTION = np.array([[x, 0.0, z] for x in BUCKET_CUT_BOX[0] for z in BUCKET_CUT_BOX[2]])
CUT_LOOKAHEAD = 0.2            # [m] ahead of the tip, along its motion, where the surface is read


def earthmoving_force(depth: float, width: float, density: float, n_gamma: float,
                      cohesion: float = 0.0, n_c: float = 0.0, g: float = 9.81) -> float:
    """The fundamental earthmoving equation's resistance [N] of a cut `depth` [m] deep and
    `width` [m] wide (no surcharge): w (gamma g d^2 N_gamma + c d N_c); density [kg/m^3],
    cohesion [Pa]; N_gamma and N_c dimensionless."""
    if depth <= 0.0:
        return 0.0
    return width * (density * g * depth * depth * n_gamma + cohesion * depth * n_c)


def cut_depth(field: 'HeightField', pivot: np.ndarray, rot: np.ndarray, tip: np.ndarray,
              direction: np.ndarray) -> float:
    """How deep [m] the bucket (pivot, rot: the bucket frame) cuts while its tip moves along the
    unit `direction`: the surface CUT_LOOKAHEAD ahead of the tip less the section's lowest
    corner (the shell behind the lip cuts too); 0 if not below it or the tip is off the field."""
    if not field.contains(tip[0], tip[1]):
        return 0.0
    ahead = tip + CUT_LOOKAHEAD * direction
    lowest = float((CUT_SECTION @ rot[2]).min()) + float(pivot[2])
    return max(0.0, field.surface(ahead[0], ahead[1]) - lowest)


class HeightField:
    """A grid of soil columns over [x0, x0 + (nx-1) cell] x [y0, y0 + (ny-1) cell].

    mass[j, i] is the column at x = x0 + i cell, y = y0 + j cell (rows along y, as MuJoCo's
    hfield data). Coordinates are in the field's own frame (the world for the pile, the truck
    frame for the bed); `base` is the z of the field's floor in that frame.
    """

    def __init__(self, x0: float, y0: float, nx: int, ny: int, cell: float, density: float,
                 base: float = 0.0):
        if nx < 2 or ny < 2:
            raise ValueError(f'a height field needs at least 2 x 2 columns, got {nx} x {ny}')
        self.x0, self.y0, self.nx, self.ny = float(x0), float(y0), int(nx), int(ny)
        self.cell, self.density, self.base = float(cell), float(density), float(base)
        self.area = self.cell * self.cell
        self.mass = np.zeros((self.ny, self.nx))
        self.xs = self.x0 + self.cell * np.arange(self.nx)
        self.ys = self.y0 + self.cell * np.arange(self.ny)

    @property
    def kg_per_m(self) -> float:
        """Mass [kg] of one metre of a column's height."""
        return self.density * self.area

    def heights(self) -> np.ndarray:
        """Column heights above the floor [m], (ny, nx)."""
        return self.mass / self.kg_per_m

    def total(self) -> float:
        return float(self.mass.sum())

    def surface(self, x: float, y: float) -> float:
        """The surface's z [m] (floor included) at the column nearest (x, y); the floor outside."""
        i = int(round((x - self.x0) / self.cell))
        j = int(round((y - self.y0) / self.cell))
        if 0 <= i < self.nx and 0 <= j < self.ny:
            return self.base + float(self.mass[j, i]) / self.kg_per_m
        return self.base

    def contains(self, x: float, y: float) -> bool:
        return (self.x0 <= x <= self.x0 + (self.nx - 1) * self.cell
                and self.y0 <= y <= self.y0 + (self.ny - 1) * self.cell)

    def window(self, xmin: float, xmax: float, ymin: float, ymax: float
               ) -> Optional[Tuple[slice, slice]]:
        """The (rows, cols) slices of the columns within a rectangle, or None if none are."""
        i0 = max(0, int(math.ceil((xmin - self.x0) / self.cell)))
        i1 = min(self.nx - 1, int(math.floor((xmax - self.x0) / self.cell)))
        j0 = max(0, int(math.ceil((ymin - self.y0) / self.cell)))
        j1 = min(self.ny - 1, int(math.floor((ymax - self.y0) / self.cell)))
        if i1 < i0 or j1 < j0:
            return None
        return slice(j0, j1 + 1), slice(i0, i1 + 1)

    # --- operations that move mass --------------------------------------------------------------
    def relax(self, angle: float, iterations: int = 4,
              region: Optional[Tuple[slice, slice]] = None) -> float:
        """Move mass downhill between 4-neighbours where the slope exceeds `angle` [rad].

        Each iteration moves a quarter of each excess height difference (so that a column with
        four lower neighbours cannot give more than it has); transfers are pairwise, so the
        total is conserved. Returns the mass moved [kg].
        """
        rows, cols = region if region is not None else (slice(None), slice(None))
        m = self.mass[rows, cols]  # a view: the changes land in self.mass
        limit = self.cell * math.tan(angle) * self.kg_per_m
        moved = 0.0
        for _ in range(iterations):
            dx = m[:, 1:] - m[:, :-1]          # right minus left
            fx = np.sign(dx) * np.maximum(np.abs(dx) - limit, 0.0) * 0.125
            dy = m[1:, :] - m[:-1, :]
            fy = np.sign(dy) * np.maximum(np.abs(dy) - limit, 0.0) * 0.125
            if not fx.any() and not fy.any():
                break
            # A positive flow goes from the higher (right/upper) column to the lower one.
            m[:, 1:] -= fx
            m[:, :-1] += fx
            m[1:, :] -= fy
            m[:-1, :] += fy
            moved += float(np.abs(fx).sum() + np.abs(fy).sum())
        np.maximum(m, 0.0, out=m)  # rounding only: flows never exceed a column's excess
        return moved

    def deposit(self, x: float, y: float, mass: float, radius: float) -> float:
        """Spread `mass` [kg] over the columns within `radius` [m] of (x, y) (at least the nearest
        one). Returns what was deposited: all of it, or 0 if (x, y) is off the field."""
        if not self.contains(x, y):
            return 0.0
        win = self.window(x - radius, x + radius, y - radius, y + radius)
        if win is None:
            win = self.window(x - self.cell, x + self.cell, y - self.cell, y + self.cell)
        rows, cols = win
        gx, gy = np.meshgrid(self.xs[cols], self.ys[rows])
        near = (gx - x) ** 2 + (gy - y) ** 2 <= radius * radius
        if not near.any():
            near = np.zeros_like(near)
            j = int(np.argmin(np.abs(self.ys[rows] - y)))
            i = int(np.argmin(np.abs(self.xs[cols] - x)))
            near[j, i] = True
        self.mass[rows, cols][near] += mass / near.sum()
        return mass

    def cut(self, centre: Sequence[float], rot: np.ndarray, box: Sequence[Sequence[float]],
            room: float, margin: float = 0.0, scoop: float = 1.0) -> Tuple[float, float, float]:
        """Cut the columns down to the lower surface of an oriented box.

        centre, rot: the box frame's origin [m] and rotation (box frame to field frame);
        box: ((x0, x1), (y0, y1), (z0, z1)) in the box frame [m], grown by `margin` in x and y;
        room: the mass [kg] the bucket can still take;
        scoop: the share in [0, 1] of the cut that enters the bucket (the rest is pushed aside):
          a bucket that moves mouth first scoops, one that moves back first displaces.
        Returns (taken, pushed, depth): the mass [kg] that goes into the bucket (at most room),
        the mass pushed to the ring of columns around the cut, and the thickest column cut [m].
        """
        c = np.asarray(centre, dtype=float)
        r = np.asarray(rot, dtype=float).reshape(3, 3)
        (bx0, bx1), (by0, by1), (bz0, bz1) = box
        lo = (bx0 - margin, by0 - margin, bz0)
        hi = (bx1 + margin, by1 + margin, bz1)
        corners = _box_corners(lo, hi) @ r.T + c
        win = self.window(corners[:, 0].min(), corners[:, 0].max(),
                          corners[:, 1].min(), corners[:, 1].max())
        if win is None:
            return 0.0, 0.0, 0.0
        rows, cols = win
        m = self.mass[rows, cols]
        if corners[:, 2].min() >= self.base + float(m.max()) / self.kg_per_m:
            return 0.0, 0.0, 0.0  # above every column under it
        t_in, t_out = box_crossings(self.xs[cols], self.ys[rows], c, r, lo, hi)
        crossed = t_in <= t_out
        if not crossed.any():
            return 0.0, 0.0, 0.0
        m = self.mass[rows, cols]
        # The box takes what lies between the line's entry and its exit; the soil above a box
        # under the surface drops into the space (a 2.5D field holds no cavities).
        floor = np.maximum(t_in - self.base, 0.0) * self.kg_per_m  # the column's mass below it
        span = np.maximum(t_out - np.maximum(t_in, self.base), 0.0) * self.kg_per_m
        excess = np.where(crossed, np.minimum(np.maximum(m - floor, 0.0), span), 0.0)
        total = float(excess.sum())
        if total <= 0.0:
            return 0.0, 0.0, 0.0
        depth = float(excess.max()) / self.kg_per_m
        m -= excess
        taken = min(total * min(max(scoop, 0.0), 1.0), max(room, 0.0))
        pushed = total - taken
        if pushed > 0.0:
            self._push_to_ring(rows, cols, crossed & (excess > 0.0), pushed)
        return taken, pushed, depth

    def _push_to_ring(self, rows: slice, cols: slice, cut: np.ndarray, mass: float) -> None:
        """Spread `mass` over the columns next to the cut ones (in the field, not cut)."""
        # Work in the window grown by one column each way (clipped to the field).
        r0, r1 = max(rows.start - 1, 0), min(rows.stop + 1, self.ny)
        c0, c1 = max(cols.start - 1, 0), min(cols.stop + 1, self.nx)
        full = np.zeros((r1 - r0, c1 - c0), dtype=bool)
        full[rows.start - r0:rows.stop - r0, cols.start - c0:cols.stop - c0] = cut
        ring = np.zeros_like(full)
        ring[1:, :] |= full[:-1, :]
        ring[:-1, :] |= full[1:, :]
        ring[:, 1:] |= full[:, :-1]
        ring[:, :-1] |= full[:, 1:]
        ring &= ~full
        if not ring.any():  # the cut covers the field: put it back where it was cut
            ring = full
        self.mass[r0:r1, c0:c1][ring] += mass / ring.sum()


def box_crossings(xs: np.ndarray, ys: np.ndarray, centre: np.ndarray, rot: np.ndarray,
                  lo: Sequence[float], hi: Sequence[float]) -> Tuple[np.ndarray, np.ndarray]:
    """Where the vertical line through each column (ny, nx) (xs (nx,), ys (ny,) [m]) enters
    and leaves the oriented box [lo, hi] (its frame at `centre` turned by `rot`, box frame to
    field frame): (t_in, t_out), the z [m] of entry and exit; t_in > t_out where it misses."""
    c = np.asarray(centre, dtype=float)
    r = np.asarray(rot, dtype=float).reshape(3, 3)
    dx = np.asarray(xs, dtype=float)[None, :] - c[0]  # (1, nc): broadcast over the rows
    dy = np.asarray(ys, dtype=float)[:, None] - c[1]  # (nr, 1)
    shape = (dy.shape[0], dx.shape[1])
    # The vertical line through each column, in the box frame: a + t b, t the field's z,
    # a = (column - c) r and b = r[2] (the field's z axis in the box frame).
    t_in = np.full(shape, -np.inf)
    t_out = np.full(shape, np.inf)
    for k in range(3):
        a = dx * r[0, k] + dy * r[1, k] - c[2] * r[2, k]
        b = r[2, k]
        if abs(b) < 1e-12:
            outside = np.broadcast_to((a < lo[k]) | (a > hi[k]), shape)
            t_in[outside], t_out[outside] = np.inf, -np.inf
            continue
        t0 = (lo[k] - a) / b
        t1 = (hi[k] - a) / b
        np.maximum(t_in, np.minimum(t0, t1), out=t_in)
        np.minimum(t_out, np.maximum(t0, t1), out=t_out)
    return t_in, t_out


def _box_corners(lo: Sequence[float], hi: Sequence[float]) -> np.ndarray:
    """The 8 corners (8, 3) of the box [lo, hi]."""
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                     for z in (lo[2], hi[2])])


def inpaint(heights: np.ndarray, max_iterations: int = 200) -> np.ndarray:
    """Heights (ny, nx) with each NaN cell set to the mean of its known (or already filled)
    4-neighbours, growing inwards from what is known; 0 where nothing is known."""
    h = np.array(heights, dtype=float, copy=True)
    known = np.isfinite(h)
    if not known.any():
        return np.zeros_like(h)
    for _ in range(max_iterations):
        if known.all():
            break
        total = np.zeros_like(h)
        count = np.zeros_like(h)
        v = np.where(known, h, 0.0)
        k = known.astype(float)
        total[1:, :] += v[:-1, :]
        count[1:, :] += k[:-1, :]
        total[:-1, :] += v[1:, :]
        count[:-1, :] += k[1:, :]
        total[:, 1:] += v[:, :-1]
        count[:, 1:] += k[:, :-1]
        total[:, :-1] += v[:, 1:]
        count[:, :-1] += k[:, 1:]
        grow = ~known & (count > 0)
        h[grow] = total[grow] / count[grow]
        known |= grow
    return np.where(known, h, 0.0)
