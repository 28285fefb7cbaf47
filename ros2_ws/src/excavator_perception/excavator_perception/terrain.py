"""Height maps of the soil from point clouds (no rclpy): the pile in the work area, the load in
the truck's bed.

A TerrainMap is a regular grid of cells in a frame (base_link for the work area, the perceived
truck frame for the bed). Each cloud updates the cells it sees: a cell with at least
min_points points takes the `quantile` of their heights (a low quantile in the bed, where a
cell at a wall also holds points of the wall's face). A cell's height is the median of its
last `history` observations: a stream of soil falling from the bucket, seen once or twice on
its way, does not become the surface. Cells a cloud does not see keep what they had: the bucket
hides part of the bed while it dumps, and the surface does not change where nobody looks. A
cell never seen is NaN. But a cut's floor, behind its walls, may not be seen again for many
passes, and the map then offers soil that was dug out (measured against the simulator's pile:
up to 3.6 m^2 of cells 0.3 m or more too high within reach, 2.5 t that was not there, where
the next digs came up a quarter full). So the pile map also uses free space
(TerrainMap.carve): a sensor's ray to a point passed over the cells on its way, and where
enough rays passed well under a cell's height, the cell comes down to them. And the machine
knows where its own bucket went (TerrainMap.sweep, from the joints and the machine model): the
cells its box crossed hold no soil above where the box entered them, which puts the cut just
made into the map while the bucket still hides it from every sensor.

The bed's mass is its volume above the floor times the bulk density of the loose soil (the
autonomy's parameter, not the simulator's truth). Cells of the bed never seen are filled in
from their seen neighbours once `min_seen_share` of the bed has been seen; before that they
count as empty, a lower bound (a few cells on a heap's top say nothing of the rest: filled in
from them, they once made a 15 t load of a 6 t one).

StampWatch tells a reset (sim time going back) from sources that lag one another: each
source's stamps are compared with its own newest only (a 1 Hz camera's newest image is up to
1 s older than a 10 Hz one's, more on a busy machine; compared with the newest of all, it
once looked like a reset and made the maps forget the bed in the middle of a job).
"""
from dataclasses import dataclass
import math
from typing import Optional, Sequence, Tuple

from excavator_common.heightfield import box_crossings, BUCKET_CUT_BOX, inpaint
import numpy as np


@dataclass
class GridSpec:
    """Cells of size `resolution` [m], centres at (x0 + i res, y0 + j res), i < nx, j < ny."""

    x0: float
    y0: float
    resolution: float
    nx: int
    ny: int

    def __post_init__(self):
        if not (math.isfinite(self.resolution) and self.resolution > 0.0):
            raise ValueError(f'resolution must be > 0 [m], got {self.resolution}')
        if self.nx < 1 or self.ny < 1:
            raise ValueError(f'a grid needs at least 1 x 1 cells, got {self.nx} x {self.ny}')

    @classmethod
    def covering(cls, x_range: Sequence[float], y_range: Sequence[float],
                 resolution: float) -> 'GridSpec':
        """The grid whose cells tile [x0, x1] x [y0, y1] [m]."""
        nx = max(1, int(round((x_range[1] - x_range[0]) / resolution)))
        ny = max(1, int(round((y_range[1] - y_range[0]) / resolution)))
        return cls(x_range[0] + 0.5 * resolution, y_range[0] + 0.5 * resolution, resolution,
                   nx, ny)

    def cell(self, x: np.ndarray, y: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(i, j, inside) of points: their cells' indices and whether they fall in the grid."""
        i = np.floor((np.asarray(x) - self.x0) / self.resolution + 0.5).astype(int)
        j = np.floor((np.asarray(y) - self.y0) / self.resolution + 0.5).astype(int)
        return i, j, (i >= 0) & (i < self.nx) & (j >= 0) & (j < self.ny)

    def centres(self) -> Tuple[np.ndarray, np.ndarray]:
        """Cell centres (ny, nx) x and y [m]."""
        return np.meshgrid(self.x0 + self.resolution * np.arange(self.nx),
                           self.y0 + self.resolution * np.arange(self.ny))


class TerrainMap:
    """Surface heights [m] above `floor` on a grid; NaN where never seen."""

    def __init__(self, spec: GridSpec, floor: float = 0.0, min_points: int = 3,
                 quantile: float = 0.5, history: int = 3, combine: str = 'median'):
        if not 0.0 <= quantile <= 1.0:
            raise ValueError(f'quantile must be in [0, 1], got {quantile}')
        if min_points < 1:
            raise ValueError(f'min_points must be >= 1, got {min_points}')
        self.spec, self.floor = spec, float(floor)
        self.min_points, self.quantile = int(min_points), float(quantile)
        if history < 1:
            raise ValueError(f'history must be >= 1, got {history}')
        if combine not in ('median', 'min'):
            raise ValueError(f"combine must be 'median' or 'min', got {combine!r}")
        self.combine = combine
        self.heights = np.full((spec.ny, spec.nx), np.nan)
        self.updated = np.full((spec.ny, spec.nx), -np.inf)  # [s] when each cell was seen
        self.stamp = -math.inf
        # The last `history` observations of each cell (NaN: none), a ring over the first axis.
        self._seen = np.full((history, spec.ny, spec.nx), np.nan)
        self._slot = np.zeros((spec.ny, spec.nx), dtype=int)

    def reset(self) -> None:
        self.heights[:] = np.nan
        self.updated[:] = -np.inf
        self.stamp = -math.inf
        self._seen[:] = np.nan
        self._slot[:] = 0

    def update(self, points: np.ndarray, stamp: float,
               min_points: Optional[int] = None) -> int:
        """Take a cloud (N, 3) [m] in the map's frame; return how many cells it updated.
        min_points: this cloud's (default the map's): a laser's contour has a point or two a
        cell."""
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        if not len(pts):
            return 0
        i, j, inside = self.spec.cell(pts[:, 0], pts[:, 1])
        if not inside.any():
            return 0
        flat = j[inside] * self.spec.nx + i[inside]
        z = pts[inside, 2] - self.floor
        order = np.lexsort((z, flat))          # by cell, then by height
        flat, z = flat[order], z[order]
        starts = np.flatnonzero(np.r_[True, flat[1:] != flat[:-1]])
        counts = np.diff(np.r_[starts, len(flat)])
        keep = counts >= (self.min_points if min_points is None else min_points)
        starts, counts = starts[keep], counts[keep]
        # The quantile of each cell's sorted heights (linear between the two nearest).
        pos = starts + self.quantile * (counts - 1)
        lo = np.floor(pos).astype(int)
        hi = np.minimum(lo + 1, starts + counts - 1)
        value = z[lo] + (pos - lo) * (z[hi] - z[lo])
        cells = flat[starts]
        jj, ii = np.divmod(cells, self.spec.nx)
        slot = self._slot[jj, ii]
        self._seen[slot, jj, ii] = value
        self._slot[jj, ii] = (slot + 1) % self._seen.shape[0]
        seen = self._seen[:, jj, ii]
        # The median (or the least) of what each cell has seen (1 to history observations).
        self.heights[jj, ii] = (np.nanmedian(seen, axis=0) if self.combine == 'median'
                                else np.nanmin(seen, axis=0))
        self.updated.flat[cells] = stamp
        self.stamp = max(self.stamp, stamp)
        return int(len(cells))

    def carve(self, origin: Sequence[float], points: np.ndarray, stamp: float,
              margin: float = 0.4, tolerance: float = 0.1, min_rays: int = 2,
              max_samples: int = 100000) -> int:
        """Free space from a sensor at `origin` (x, y, z [m], the map's frame): a ray to each of
        `points` (N, 3) passed over the cells on its way, so where at least min_rays rays passed
        more than `tolerance` [m] below a cell's height, the surface that it had is gone (dug
        out where no cloud saw it again: the cut's floor hidden behind its walls) and the cell
        is lowered to the min_rays-th lowest of those rays (plus tolerance), with its history.
        Not within `margin` [m] (horizontally) of a ray's end, where a point's depth error puts
        the ray under the surface that it hit, and not in cells never seen. Returns how many
        cells were lowered. At most max_samples samples (every k-th ray beyond)."""
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        h = self.heights
        if not len(pts) or not np.isfinite(h).any():
            return 0
        o = np.asarray(origin, dtype=float).reshape(3)
        top = float(np.nanmax(h)) + self.floor + tolerance   # rays above it contradict nothing
        d = pts - o
        length = np.hypot(d[:, 0], d[:, 1])
        use = length > margin + self.spec.resolution
        d, length = d[use], length[use]
        if not len(d):
            return 0
        s_end = (length - margin) / length
        with np.errstate(divide='ignore', invalid='ignore'):
            s_top = np.where(d[:, 2] < 0.0, (top - o[2]) / d[:, 2], np.inf)
        s_start = np.where(o[2] < top, 0.0, np.clip(s_top, 0.0, None))
        step = 0.5 * self.spec.resolution
        n = np.maximum(np.ceil((s_end - s_start) * length / step), 0).astype(int)
        total = int(n.sum())
        if total == 0:
            return 0
        if total > max_samples:
            k = int(math.ceil(total / max_samples))
            keep = np.zeros(len(n), dtype=bool)
            keep[::k] = True
            n = np.where(keep, n, 0)
        ray = np.repeat(np.arange(len(n)), n)
        if not len(ray):
            return 0
        first = np.repeat(np.cumsum(n) - n, n)
        k = np.arange(len(ray)) - first
        sv = s_start[ray] + (k + 0.5) * step / length[ray]
        x = o[0] + sv * d[ray, 0]
        y = o[1] + sv * d[ray, 1]
        z = o[2] + sv * d[ray, 2] - self.floor
        i, j, inside = self.spec.cell(x, y)
        i, j, z, ray = i[inside], j[inside], z[inside], ray[inside]
        cell = j * self.spec.nx + i
        below = z + tolerance < h.flat[cell]          # NaN (never seen): False
        if not below.any():
            return 0
        cell, z, ray = cell[below], z[below], ray[below]
        # Each ray's lowest pass over each cell, then each cell's min_rays-th lowest ray.
        order = np.lexsort((z, ray, cell))
        cell, z, ray = cell[order], z[order], ray[order]
        firsts = np.r_[True, (cell[1:] != cell[:-1]) | (ray[1:] != ray[:-1])]
        cell, z = cell[firsts], z[firsts]
        order = np.lexsort((z, cell))
        cell, z = cell[order], z[order]
        starts = np.flatnonzero(np.r_[True, cell[1:] != cell[:-1]])
        counts = np.diff(np.r_[starts, len(cell)])
        ok = counts >= min_rays
        if not ok.any():
            return 0
        cells = cell[starts[ok]]
        value = z[starts[ok] + min_rays - 1] + tolerance
        jj, ii = np.divmod(cells, self.spec.nx)
        self.heights[jj, ii] = np.minimum(self.heights[jj, ii], value)
        self._seen[:, jj, ii] = np.minimum(self._seen[:, jj, ii], value[None, :])
        self.updated[jj, ii] = stamp
        return int(len(cells))

    def sweep(self, centre: Sequence[float], rot: np.ndarray, box: Sequence[Sequence[float]],
              stamp: float) -> int:
        """Free space from the machine's own bucket: the oriented box [lo, hi] = box (its frame
        at `centre` [m] turned by `rot`, in the map's frame) holds no soil, and soil over it
        falls in (a height map holds no cavities), so each seen cell whose vertical line
        crosses the box stands at most where the line enters it. Lowers those cells, with
        their history; returns how many. The cut just made, which the bucket itself hides
        from the sensors until the turret faces it again, is then known at once."""
        (bx0, bx1), (by0, by1), (bz0, bz1) = box
        lo, hi = (bx0, by0, bz0), (bx1, by1, bz1)
        c = np.asarray(centre, dtype=float).reshape(3)
        r = np.asarray(rot, dtype=float).reshape(3, 3)
        corners = np.array([[x, y, z] for x in (bx0, bx1) for y in (by0, by1)
                            for z in (bz0, bz1)]) @ r.T + c
        s = self.spec
        i0 = max(0, int(math.ceil((corners[:, 0].min() - s.x0) / s.resolution)))
        i1 = min(s.nx - 1, int(math.floor((corners[:, 0].max() - s.x0) / s.resolution)))
        j0 = max(0, int(math.ceil((corners[:, 1].min() - s.y0) / s.resolution)))
        j1 = min(s.ny - 1, int(math.floor((corners[:, 1].max() - s.y0) / s.resolution)))
        if i0 > i1 or j0 > j1:
            return 0
        h = self.heights[j0:j1 + 1, i0:i1 + 1]
        if not np.isfinite(h).any() or \
                corners[:, 2].min() - self.floor >= float(np.nanmax(h)):
            return 0   # above every cell under it
        xs = s.x0 + s.resolution * np.arange(i0, i1 + 1)
        ys = s.y0 + s.resolution * np.arange(j0, j1 + 1)
        t_in, t_out = box_crossings(xs, ys, c, r, lo, hi)
        low = np.maximum(t_in - self.floor, 0.0)
        lower = (t_in <= t_out) & (low < h)          # NaN (never seen): False
        if not lower.any():
            return 0
        jj, ii = np.nonzero(lower)
        jj, ii, value = jj + j0, ii + i0, low[lower]
        self.heights[jj, ii] = value
        self._seen[:, jj, ii] = np.minimum(self._seen[:, jj, ii], value[None, :])
        self.updated[jj, ii] = stamp
        self.stamp = max(self.stamp, stamp)
        return int(len(jj))

    def seen_share(self) -> float:
        return float(np.isfinite(self.heights).mean())

    def volume(self) -> float:
        """[m^3] of material above the floor over the cells seen."""
        h = self.heights[np.isfinite(self.heights)]
        return float(np.maximum(h, 0.0).sum()) * self.spec.resolution ** 2

    def filled(self, unknown: float = 0.0) -> np.ndarray:
        """The heights with the cells never seen set to `unknown`."""
        return np.where(np.isfinite(self.heights), self.heights, unknown)

    def inpainted(self, max_iterations: int = 200) -> np.ndarray:
        """The heights with each cell never seen filled in from its seen neighbours
        (excavator_common.heightfield.inpaint); 0 where nothing was seen."""
        return inpaint(self.heights, max_iterations)


class StampWatch:
    """Tells when sim time went back (a reset, a bag played again) on any of several sources,
    each compared with its own newest stamp [s]."""

    def __init__(self, jump: float = 1.0):
        if not jump > 0.0:
            raise ValueError(f'jump must be > 0 [s], got {jump}')
        self.jump = float(jump)
        self.newest: dict = {}

    def went_back(self, source: str, t: float) -> bool:
        """Take a stamp of a source; True if it is more than `jump` before that source's newest
        (then every source starts again from this stamp)."""
        prev = self.newest.get(source)
        if prev is not None and t < prev - self.jump:
            self.newest = {source: t}
            return True
        self.newest[source] = t if prev is None else max(prev, t)
        return False


def to_frame(points: np.ndarray, x: float, y: float, yaw: float) -> np.ndarray:
    """Points (N, 3) of base_link in a frame at (x, y) [m] turned by yaw [rad] (z unchanged)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = pts[:, 0] - x, pts[:, 1] - y
    return np.column_stack([c * dx + s * dy, -s * dx + c * dy, pts[:, 2]])


@dataclass
class BedConfig:
    """The bed's inside in the truck frame [m] (the description model's), and the soil."""

    x_range: Tuple[float, float] = (-2.6, 2.6)
    y_range: Tuple[float, float] = (-1.15, 1.15)
    floor: float = 1.45          # [m] the floor's top
    wall_top: float = 2.5        # [m]
    wall_margin: float = 0.2     # [m] points this close to a wall are not used (its face,
    #                              its top's edge: stereo puts some of those points inside)
    resolution: float = 0.2      # [m]
    density: float = 1600.0      # [kg/m^3] the loose soil's bulk density
    max_height: float = 1.4      # [m] above the floor: points higher are not the load (the
    #                              walls' top is 1.05 m up; a heap stands less above it)
    min_seen_share: float = 0.3  # of the bed's cells seen before the unseen ones are filled
    #                              in from their neighbours (before: they count as empty)


class BedMap:
    """The load in the bed from clouds in base_link and the perceived truck pose."""

    def __init__(self, cfg: Optional[BedConfig] = None, min_points: int = 3):
        self.cfg = cfg or BedConfig()
        c = self.cfg
        # A cell is its newest observation: the boom's pair sees a part of the bed once or
        # twice a pass, and the least of two (against soil falling through the view) kept
        # every heap out of the map for a pass, a third of the load (measured on a run's bag).
        # The falling stream is kept out by the caller instead (the column under the bucket).
        self.map = TerrainMap(GridSpec.covering(c.x_range, c.y_range, c.resolution),
                              floor=c.floor, min_points=min_points, quantile=0.5, history=1)

    def update(self, points: np.ndarray, truck: Tuple[float, float, float],
               stamp: float) -> int:
        c = self.cfg
        local = to_frame(points, *truck)
        m = c.wall_margin
        keep = ((local[:, 0] > c.x_range[0] + m) & (local[:, 0] < c.x_range[1] - m)
                & (local[:, 1] > c.y_range[0] + m) & (local[:, 1] < c.y_range[1] - m)
                & (local[:, 2] > c.floor - 0.2) & (local[:, 2] < c.floor + c.max_height))
        return self.map.update(local[keep], stamp)

    def heights(self) -> np.ndarray:
        """The load's height above the floor [m] in every cell: what was seen, and the cells
        never seen (behind the bucket, at the walls) filled in from their seen neighbours, or
        0 while less than min_seen_share of the bed has been seen."""
        if self.map.seen_share() < self.cfg.min_seen_share:
            return np.maximum(self.map.filled(0.0), 0.0)
        return np.maximum(self.map.inpainted(), 0.0)

    def volume(self) -> float:
        """[m^3] of the load, the cells never seen filled in (heights())."""
        return float(self.heights().sum()) * self.map.spec.resolution ** 2

    def mass(self) -> float:
        """[kg]: volume() x the bulk density."""
        return self.volume() * self.cfg.density

    def centre_offset(self) -> float:
        """[m] the load's centre of mass from the bed's centre, horizontally (0 if empty)."""
        h = self.heights()
        if h.sum() <= 0.0:
            return 0.0
        gx, gy = self.map.spec.centres()
        cx = (self.cfg.x_range[0] + self.cfg.x_range[1]) / 2.0
        cy = (self.cfg.y_range[0] + self.cfg.y_range[1]) / 2.0
        return float(math.hypot((h * gx).sum() / h.sum() - cx, (h * gy).sum() / h.sum() - cy))


@dataclass
class WorkAreaConfig:
    """The work area in base_link [m] where the pile may be."""

    x_range: Tuple[float, float] = (3.0, 15.0)
    y_range: Tuple[float, float] = (-8.0, 6.0)
    resolution: float = 0.2      # [m]
    max_height: float = 4.0      # [m] higher points are not soil
    truck_margin: float = 0.5    # [m] around the perceived truck: not the pile
    # Free space (TerrainMap.carve), for clouds given with their sensor's origin: cells that
    # carve_min_rays rays passed more than carve_tolerance under are lowered, except within
    # carve_margin of the rays' ends. carve_min_rays 0: off.
    carve_margin: float = 0.4    # [m]
    carve_tolerance: float = 0.1  # [m]
    carve_min_rays: int = 2
    # Free space from the bucket (PileMap.sweep: the bucket's box at the joints' positions):
    # the cells it crossed stand at most where it entered them. False: off.
    bucket_sweep: bool = True


class PileMap:
    """The surface of the work area (the pile) from clouds in base_link."""

    def __init__(self, cfg: Optional[WorkAreaConfig] = None, min_points: int = 3,
                 truck_footprint: Tuple[Tuple[float, float], Tuple[float, float]] = (
                     (-2.65, 4.05), (-1.2, 1.2))):
        self.cfg = cfg or WorkAreaConfig()
        c = self.cfg
        self.footprint = truck_footprint
        self.map = TerrainMap(GridSpec.covering(c.x_range, c.y_range, c.resolution),
                              floor=0.0, min_points=min_points, quantile=0.5)
        self.carved = 0   # cells lowered by free space, in all
        self.swept = 0    # cells lowered by the bucket's own volume, in all

    def update(self, points: np.ndarray, truck: Optional[Tuple[float, float, float]],
               stamp: float, min_points: Optional[int] = None,
               origin: Optional[Sequence[float]] = None) -> int:
        """Take a cloud in base_link (the perceived truck's points left out); with its sensor's
        `origin`, the free space along its rays lowers the cells that the pile no longer fills
        (WorkAreaConfig's carve_*) before the points update theirs. Returns the cells the points
        updated."""
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        keep = (pts[:, 2] < self.cfg.max_height) & (pts[:, 2] > -0.5)
        if truck is not None:
            local = to_frame(pts, *truck)
            (x0, x1), (y0, y1) = self.footprint
            m = self.cfg.truck_margin
            keep &= ~((local[:, 0] > x0 - m) & (local[:, 0] < x1 + m)
                      & (local[:, 1] > y0 - m) & (local[:, 1] < y1 + m))
        c = self.cfg
        if origin is not None and c.carve_min_rays > 0:
            self.carved += self.map.carve(origin, pts[keep], stamp, c.carve_margin,
                                          c.carve_tolerance, c.carve_min_rays)
        return self.map.update(pts[keep], stamp, min_points)

    def sweep(self, centre: Sequence[float], rot: np.ndarray, stamp: float,
              box: Sequence[Sequence[float]] = BUCKET_CUT_BOX) -> int:
        """The bucket's box (its frame at `centre`, `rot` in base_link) is free of soil
        (TerrainMap.sweep), unless WorkAreaConfig.bucket_sweep is off; returns the cells
        lowered."""
        if not self.cfg.bucket_sweep:
            return 0
        n = self.map.sweep(centre, rot, box, stamp)
        self.swept += n
        return n
