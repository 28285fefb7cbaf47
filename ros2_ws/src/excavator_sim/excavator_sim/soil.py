"""Soil as height fields: the pile the bucket digs and the load in the truck bed (numpy only).

A HeightField is a grid of soil columns. Its state is the mass of each column [kg]; a column's
height is its mass over (bulk density x cell area). Mass is what every operation moves, from one
column to another or across the field's edge to a named account (the bucket, the spill), and it
is never created or destroyed, so that pile + bucket + bed + spilled + in flight equals the total
in every step up to float rounding (tests/test_soil.py and excavator_sim's test_scene_soil.py).

Three operations:

- cut(): the bucket, an oriented box, takes the soil it sweeps. For each column whose vertical
  line crosses the box, the column loses the soil between where the line enters the box and where
  it leaves it (soil above a buried box drops into the space: a 2.5D field holds no cavities).
  The share that enters through the mouth goes into the bucket, up to what it can still take;
  the rest is pushed to the ring of columns just outside the cut (what a bucket moving back
  first, or a full one, bulldozes).
- relax(): a cellular automaton that moves mass downhill between 4-neighbours wherever the slope
  exceeds the angle of repose, as soil_dynamics_cpp (KennyVilella) does for its terrain.
- deposit(): a particle that came to rest on a field merges into it: its mass spreads over the
  columns within a radius.

The resistance of the soil to the cutting edge follows the fundamental earthmoving equation
(Reece 1964; McKyes 1985, ch. 4):

    F = w (gamma g d^2 N_gamma + c d N_c + q d N_q)

w the blade width [m], gamma the bulk density [kg/m^3], g gravity [m/s^2], d the cut depth [m],
c the cohesion [Pa], q the surcharge [Pa], and N_gamma, N_c, N_q dimensionless factors of the
soil's friction angle, the soil-steel friction and the rake angle. For a loose cohesionless soil
(c = 0, q = 0) only the first term remains; N_gamma is a parameter (SoilConfig.n_gamma).
"""
from dataclasses import dataclass
import math
from typing import Optional, Sequence, Tuple

import numpy as np


@dataclass
class SoilConfig:
    """The pile and the soil's properties. Units: m, kg, s, rad."""

    pile_xy: Tuple[float, float] = (7.5, -1.0)   # [m] the pile's centre in the world/base frame
    pile_mass: float = 30000.0        # [kg] at least 1.5 x the truck's rated payload
    pile_height: float = 1.8          # [m] of the flat top
    density: float = 1600.0           # [kg/m^3] loose bulk density (as the particles: 1.6 t/m^3)
    repose_angle: float = math.radians(35.0)   # [rad] angle of repose of the loose soil
    pile_angle: float = math.radians(30.0)     # [rad] the starting pile's slopes (below repose)
    cell: float = 0.1                 # [m] grid spacing of the height fields
    pile_half_size: float = 4.0       # [m] the pile's field spans +-this about its centre
    n_gamma: float = 8.0              # N_gamma of the earthmoving equation (loose sand, 45 deg
    #                                   rake: McKyes 1985's charts give 5 to 15)
    cohesion: float = 0.0             # [Pa] c
    n_c: float = 0.0                  # N_c
    resistance_speed: float = 0.05    # [m/s] the resistance ramps up to full over this speed
    bucket_capacity: float = 1840.0   # [kg] heaped: 1.15 m^3 at the density (nominal 1.0 m^3)
    rest_speed: float = 0.05          # [m/s] a free particle slower than this is at rest
    rest_time: float = 0.3            # [s] at rest this long, it merges into the field below it
    deposit_radius: float = 0.25      # [m] a merged particle spreads over this radius

    def validate(self) -> None:
        for name in ('pile_height', 'density', 'cell', 'pile_half_size', 'n_gamma',
                     'resistance_speed', 'bucket_capacity', 'rest_speed', 'rest_time',
                     'deposit_radius'):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0.0:
                raise ValueError(f'soil: {name} must be a positive finite number, got {value}')
        if not math.isfinite(self.pile_mass) or self.pile_mass < 0.0:
            raise ValueError(f'soil: pile_mass must be >= 0 [kg], got {self.pile_mass}')
        if not 0.0 < self.repose_angle < math.radians(60.0):
            raise ValueError('soil: repose_angle must be in (0, 60) deg, got '
                             f'{math.degrees(self.repose_angle):.1f} deg')
        if not 0.0 < self.pile_angle <= self.repose_angle:
            raise ValueError('soil: pile_angle must be in (0, repose_angle], got '
                             f'{math.degrees(self.pile_angle):.1f} deg')
        if len(self.pile_xy) != 2 or not all(map(math.isfinite, self.pile_xy)):
            raise ValueError(f'soil: pile_xy must be 2 finite numbers [m], got {self.pile_xy}')
        if self.cohesion < 0.0 or self.n_c < 0.0:
            raise ValueError('soil: cohesion and n_c must be >= 0')
        if self.pile_mass > 0.0 and self.pile_volume_capacity() < self.pile_mass / self.density:
            raise ValueError(
                f'soil: a pile of {self.pile_mass:.0f} kg does not fit a field of '
                f'+-{self.pile_half_size} m at a {self.pile_height} m top and '
                f'{math.degrees(self.pile_angle):.0f} deg slopes; enlarge pile_half_size')

    def pile_volume_capacity(self) -> float:
        """The largest pile volume [m^3] the field holds: a frustum filling it."""
        b = self.pile_half_size - self.cell
        a = b - self.pile_height / math.tan(self.pile_angle)
        if a <= 0.0:
            return 0.0
        return math.pi * self.pile_height / 3.0 * (a * a + a * b + b * b)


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
        dx = self.xs[cols][None, :] - c[0]  # (1, nc): broadcast over the rows
        dy = self.ys[rows][:, None] - c[1]  # (nr, 1)
        # The vertical line through each column, in the box frame: a + t b, t the field's z,
        # a = (column - c) r and b = r[2] (the field's z axis in the box frame).
        t_in = np.full(m.shape, -np.inf)
        t_out = np.full(m.shape, np.inf)
        for k in range(3):
            a = dx * r[0, k] + dy * r[1, k] - c[2] * r[2, k]
            b = r[2, k]
            if abs(b) < 1e-12:
                outside = (a < lo[k]) | (a > hi[k])
                t_in[outside], t_out[outside] = np.inf, -np.inf
                continue
            t0 = (lo[k] - a) / b
            t1 = (hi[k] - a) / b
            np.maximum(t_in, np.minimum(t0, t1), out=t_in)
            np.minimum(t_out, np.maximum(t0, t1), out=t_out)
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


def _box_corners(lo: Sequence[float], hi: Sequence[float]) -> np.ndarray:
    """The 8 corners (8, 3) of the box [lo, hi]."""
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                     for z in (lo[2], hi[2])])


def make_pile(cfg: SoilConfig) -> HeightField:
    """The starting pile: a frustum with pile_angle slopes and a flat top of pile_height, whose
    radius is chosen so that the columns hold pile_mass exactly (the last step scales)."""
    cfg.validate()
    half, cell = cfg.pile_half_size, cfg.cell
    n = int(round(2.0 * half / cell)) + 1
    field = HeightField(cfg.pile_xy[0] - half, cfg.pile_xy[1] - half, n, n, cell, cfg.density)
    if cfg.pile_mass <= 0.0:
        return field
    gx, gy = np.meshgrid(field.xs - cfg.pile_xy[0], field.ys - cfg.pile_xy[1])
    rad = np.hypot(gx, gy)
    slope = math.tan(cfg.pile_angle)

    def shape(top_radius: float) -> np.ndarray:
        return np.clip((top_radius - rad) * slope + cfg.pile_height, 0.0, cfg.pile_height)

    target = cfg.pile_mass / field.kg_per_m  # the sum of the heights [m]
    lo, hi = -cfg.pile_height / slope, half
    for _ in range(60):  # bisection on the flat top's radius
        mid = 0.5 * (lo + hi)
        if shape(mid).sum() < target:
            lo = mid
        else:
            hi = mid
    h = shape(hi)
    h[0, :] = h[-1, :] = h[:, 0] = h[:, -1] = 0.0  # the field's edge stays on the ground
    field.mass = h * (target / h.sum()) * field.kg_per_m
    return field


def earthmoving_force(depth: float, width: float, cfg: SoilConfig, g: float = 9.81) -> float:
    """The fundamental earthmoving equation's resistance [N] of a cut `depth` [m] deep and
    `width` [m] wide (no surcharge): w (gamma g d^2 N_gamma + c d N_c)."""
    if depth <= 0.0:
        return 0.0
    return width * (cfg.density * g * depth * depth * cfg.n_gamma + cfg.cohesion * depth * cfg.n_c)
