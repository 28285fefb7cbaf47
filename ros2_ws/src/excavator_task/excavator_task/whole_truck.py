"""The whole truck's choices, from perception's height maps (no rclpy): where to dig next, where
in the bed to dump, how much each cut should take, and when the truck is full.

- choose_entry: the entry for the next cut, where the dig primitive starts (its tip entry_height
  above the pile's face, teeth down). Along rays from the swing axis across the pile, the face
  is the first cell at least face_height high (else low_face_height); the ray whose cut
  corridor (the bucket's width, drag_length towards the machine from the face) holds the most
  soil above the cut's floor wins, so that the bucket fills where the face is fullest and the
  pile is taken down evenly. choose_entries gives the best few, on distinct rays (the high
  faces first): the task has the planner predict the fill of a dig from each (the corridor is
  a rough guide; the fitted dig's prediction, which keeps the bucket above the ground and
  within the efforts, is not) and takes the fullest.
- choose_dump_spot: where over the bed the next bucket goes, as an offset in the truck frame from
  the bed's centre. Each candidate spot is scored by how high the load already is under the
  bucket's footprint, plus how far the load's centre of mass would be from the bed's centre
  with this bucket added (weight centre_weight): the lowest spot that keeps the load centred.
  A spot where the load already stands within heap_height of the walls' top is not used.
- fill_for_pass: the cut's mass: a full bucket, or what is left to the target, within
  [min_fill, full].
- fill_request: what the cut is fitted to for that mass: corrected by what the last cuts
  took (weighed) of their predictions.
- truck_full: the perceived load reached the target (less tolerance), or what is left is less
  than a useful bucket.
"""
from dataclasses import dataclass
import math
from typing import List, Optional, Sequence, Tuple

import numpy as np

TIP = 1.5     # [m] pivot to tip along the bucket's chord


@dataclass
class MapState:
    """A perceived height map (excavator_interfaces/HeightMap) as arrays."""

    stamp: float            # [s] sim time
    frame: str
    x0: float               # [m] centre of cell (0, 0)
    y0: float
    resolution: float       # [m]
    heights: np.ndarray     # (ny, nx) [m] above the floor, NaN: never seen
    mass_kg: float = 0.0
    centre_offset_m: float = 0.0
    seen_share: float = 0.0

    def at(self, x: float, y: float) -> float:
        """Height [m] of the cell nearest (x, y); NaN outside or unseen."""
        i = int(round((x - self.x0) / self.resolution))
        j = int(round((y - self.y0) / self.resolution))
        ny, nx = self.heights.shape
        if 0 <= i < nx and 0 <= j < ny:
            return float(self.heights[j, i])
        return math.nan

    def centres(self) -> Tuple[np.ndarray, np.ndarray]:
        ny, nx = self.heights.shape
        return np.meshgrid(self.x0 + self.resolution * np.arange(nx),
                           self.y0 + self.resolution * np.arange(ny))


@dataclass
class DigChoice:
    entry: np.ndarray       # pivot pose x, y, z [m], q [rad]
    face_xy: Tuple[float, float]   # [m] the tip's point on the face
    face_height: float      # [m] the surface there
    corridor_kg: float      # the soil in the cut's corridor
    angle: float            # [rad] of the ray


@dataclass
class EntryConfig:
    entry_height: float = 0.5     # [m] of the tip above the face (as the demonstration's entry)
    entry_pitch: float = 1.2      # [rad] teeth down, the mouth towards the machine
    # [m] the face: the first cell at least this high on a ray (up the slope from the foot: a
    # dig kept above the ground takes a full bucket there; from 0.6 m, one in three did, on the
    # starting pile); where no ray has one, the first at least low_face_height
    face_height: float = 0.9
    low_face_height: float = 0.6
    drag_length: float = 1.9      # [m] of the cut's corridor towards the machine
    cut_depth: float = 0.5        # [m] the corridor's floor below the face's surface
    width: float = 1.2            # [m] the bucket's
    r_min: float = 5.0            # [m] the rays from the swing axis: from here
    r_max: float = 9.0            # [m] to the farthest tip the dig can reach
    angle_step: float = math.radians(2.0)
    density: float = 1600.0       # [kg/m^3]


def tip_to_pivot(angle: float, r: float, z: float, q: float) -> np.ndarray:
    """The pivot pose whose tip is at radius r [m] on the ray at `angle` [rad], height z [m]."""
    rp = r - TIP * math.cos(q)
    return np.array([rp * math.cos(angle), rp * math.sin(angle), z + TIP * math.sin(q), q])


def choose_entry(pile: MapState, cfg: Optional[EntryConfig] = None,
                 angles: Optional[Sequence[float]] = None,
                 zone: Optional[Sequence[float]] = None,
                 avoid: Sequence[float] = ()) -> Optional[DigChoice]:
    """The entry of the next cut (see the module), or None if no ray within reach meets a
    face (choose_entries' best; the same arguments)."""
    best = choose_entries(pile, cfg, angles, zone, avoid, 1)
    return best[0] if best else None


def choose_entries(pile: MapState, cfg: Optional[EntryConfig] = None,
                   angles: Optional[Sequence[float]] = None,
                   zone: Optional[Sequence[float]] = None,
                   avoid: Sequence[float] = (), count: int = 1) -> List[DigChoice]:
    """Up to `count` entries for the next cut, on faces face_height high before those only
    low_face_height high, the most soil in their corridors first, their rays at least a
    bucket's width apart at r_max (distinct cuts); none if no ray within reach meets a face.
    zone: (x, y, radius) [m], the dig zone: only cells in it are soil to dig (elsewhere a cell
    may be anything that stands above the ground). avoid: the angles [rad] of the last cuts,
    whose corridors are dug out (and, hidden by the bucket while it dug, may not be seen yet
    as they are now): rays within the bucket's width of them are not used, so that the face
    is worked cut beside cut, as an operator does."""
    cfg = cfg or EntryConfig()
    # The faces face_height high first, then the low ones; each the most soil first (stable:
    # of equals, the first ray).
    found = []
    for face in (cfg.face_height, cfg.low_face_height):
        found += sorted(_entries(pile, cfg, face, angles, zone, avoid),
                        key=lambda d: -d.corridor_kg)
    out: List[DigChoice] = []
    for d in found:
        if len(out) >= count:
            break
        if not _near_any(d.angle, [o.angle for o in out], cfg):
            out.append(d)
    return out


def _near_any(angle: float, rays: Sequence[float], cfg: EntryConfig) -> bool:
    """Whether the ray at `angle` [rad] is within a bucket's width (at r_max) of one of `rays`."""
    return any(abs(math.remainder(angle - a, 2 * math.pi)) * cfg.r_max < cfg.width for a in rays)


def _entries(pile: MapState, cfg: EntryConfig, face_height: float,
             angles: Optional[Sequence[float]], zone: Optional[Sequence[float]],
             avoid: Sequence[float]) -> List[DigChoice]:
    """An entry on each ray (of `angles`, or across the pile) whose face is face_height [m]
    high, not within a bucket's width of the `avoid` rays."""
    h = pile.heights
    if not np.isfinite(h).any():
        return []
    gx, gy = pile.centres()
    known = np.isfinite(h)
    if zone is not None and zone[2] > 0.0:
        known &= np.hypot(gx - zone[0], gy - zone[1]) <= zone[2]
    hh = np.where(known, h, 0.0)
    h = np.where(known, h, np.nan)
    high = known & (h >= face_height)
    if not high.any():
        return []
    if angles is None:   # across the cells that are high enough, a little beyond
        a = np.arctan2(gy[high], gx[high])
        angles = np.arange(a.min() - 0.05, a.max() + 0.05 + 1e-9, cfg.angle_step)
    found: List[DigChoice] = []
    rs = np.arange(cfg.r_min, cfg.r_max + 1e-9, 0.5 * pile.resolution)
    cell_kg = cfg.density * pile.resolution ** 2
    for angle in angles:
        c, s = math.cos(angle), math.sin(angle)
        if _near_any(angle, avoid, cfg):
            continue
        face = None
        for r in rs:
            i = int(round((r * c - pile.x0) / pile.resolution))
            j = int(round((r * s - pile.y0) / pile.resolution))
            z = h[j, i] if 0 <= i < h.shape[1] and 0 <= j < h.shape[0] else math.nan
            if math.isfinite(z) and z >= face_height:
                face = (r, z)
                break
        if face is None:
            continue
        r_face, z_face = face
        # The corridor: along the ray from r_face - drag_length to r_face, the bucket's width
        # across it; the soil above the cut's floor (z_face - cut_depth at the face, rising
        # with the face's slope towards the machine: the floor follows the surface down).
        along = gx * c + gy * s
        across = -gx * s + gy * c
        inside = (along >= r_face - cfg.drag_length) & (along <= r_face + pile.resolution) & \
            (np.abs(across) <= 0.5 * cfg.width)
        floor = z_face - cfg.cut_depth
        kg = float(np.maximum(hh[inside] - floor, 0.0).sum()) * cell_kg
        entry = tip_to_pivot(angle, r_face, z_face + cfg.entry_height, cfg.entry_pitch)
        found.append(DigChoice(entry, (r_face * c, r_face * s), z_face, kg, float(angle)))
    return found


@dataclass
class DumpConfig:
    # [m] in the truck frame: along the bed, less far towards the cab (+x), which the bucket
    # must keep clear of
    x_spots: Tuple[float, ...] = (-1.6, -0.8, 0.0, 0.8, 1.3)
    y_spots: Tuple[float, ...] = (0.0,)
    footprint: Tuple[float, float] = (1.4, 1.4)   # [m] where a dumped bucket lands
    bucket_kg: float = 1600.0
    centre_weight: float = 0.2    # [m of height per m of centre offset]
    wall_height: float = 1.05     # [m] the walls' top above the floor
    heap_height: float = 0.45     # [m] a bucket's heap on what is there
    density: float = 1600.0


def choose_dump_spot(bed: Optional[MapState], cfg: Optional[DumpConfig] = None,
                     dumped: Sequence[Tuple[float, float, float]] = (),
                     exclude: Sequence[Tuple[float, float]] = ()
                     ) -> Tuple[float, float, str]:
    """(dx, dy, why): the next dump's offset [m] from the bed's centre in the truck frame.

    dumped: the task's own record of the dumps so far, (dx, dy [m], kg) each: a cell is at
    least as high as they make it, each spread evenly over its footprint (the bed map can miss
    a heap its cameras see badly, and the chooser would dump there again and again).
    exclude: spots (dx, dy) not to choose (the load there could not be planned clear of the
    truck).
    """
    cfg = cfg or DumpConfig()
    if bed is None or not np.isfinite(bed.heights).any():
        return 0.0, 0.0, 'the bed not perceived yet: its centre'
    gx, gy = bed.centres()
    h = np.where(np.isfinite(bed.heights), np.maximum(bed.heights, 0.0), 0.0)
    cx = float(gx.mean())
    cy = float(gy.mean())
    cell_kg = cfg.density * bed.resolution ** 2
    if dumped:
        own = np.zeros_like(h)
        for x, y, kg in dumped:
            under = (np.abs(gx - (cx + x)) <= 0.5 * cfg.footprint[0]) & \
                (np.abs(gy - (cy + y)) <= 0.5 * cfg.footprint[1])
            if under.any():
                own[under] += kg / (cell_kg * under.sum())
        h = np.maximum(h, own)
    mass = h * cell_kg
    total = float(mass.sum())
    best = None
    for x in cfg.x_spots:
        for y in cfg.y_spots:
            if any(abs(x - ex) < 1e-6 and abs(y - ey) < 1e-6 for ex, ey in exclude):
                continue
            under = (np.abs(gx - (cx + x)) <= 0.5 * cfg.footprint[0]) & \
                (np.abs(gy - (cy + y)) <= 0.5 * cfg.footprint[1])
            level = float(h[under].mean()) if under.any() else 0.0
            if level + cfg.heap_height > cfg.wall_height:
                continue
            mx = (float((mass * gx).sum()) + cfg.bucket_kg * (cx + x)) / (total + cfg.bucket_kg)
            my = (float((mass * gy).sum()) + cfg.bucket_kg * (cy + y)) / (total + cfg.bucket_kg)
            offset = math.hypot(mx - cx, my - cy)
            score = level + cfg.centre_weight * offset
            if best is None or score < best[0]:
                best = (score, x, y, level, offset)
    if best is None:
        return 0.0, 0.0, (f'every spot stands within {cfg.heap_height:g} m of the top of the '
                          'walls' + (' or was refused' if exclude else '') + ': the centre')
    _, x, y, level, offset = best
    return x, y, (f'the spot at {x:+.1f}, {y:+.1f} m (the load {level:.2f} m high there; its '
                  f'centre {offset:.2f} m off with this bucket)')


def fill_for_pass(bed_kg: float, target_kg: float, full_kg: float,
                  min_share: float = 0.35) -> float:
    """The cut's mass [kg]: a full bucket, or what is left to the target, at least min_share of
    a full one."""
    left = target_kg - bed_kg
    return float(min(full_kg, max(left, min_share * full_kg)))


def fill_request(want_kg: float, takes: Sequence[float], most_kg: float,
                 prior: float = 1.0) -> Tuple[float, str]:
    """(the fill [kg] to fit the next cut to, why): the fill wanted, over the median of what
    the last cuts took of their predicted fills (weighed / predicted: the prediction on the
    perceived pile reads the cut some 20 % rich, the soil that falls off the bucket's sides
    not counted), at most most_kg; no takes yet: over `prior` (1: the fill wanted)."""
    takes = [t for t in takes if math.isfinite(t) and t > 0.0]
    if not takes:
        if not math.isfinite(prior) or prior <= 0.0 or prior == 1.0:
            return float(want_kg), ''
        ask = float(min(most_kg, want_kg / prior))
        return ask, (f' (the cut fitted to {ask:.0f} kg: none weighed yet, a cut takes about '
                     f'{prior:.2f} of its prediction)')
    take = float(np.median(takes))
    ask = float(min(most_kg, want_kg / take))
    return ask, (f' (the cut fitted to {ask:.0f} kg: the last {len(takes)} took {take:.2f} of '
                 'their predictions, weighed)')


def truck_full(bed_kg: float, target_kg: float, full_kg: float, tolerance: float = 0.03,
               min_share: float = 0.35) -> bool:
    """The load reached the target less tolerance, or what is left is below a useful bucket
    (min_share of a full one) and the load is within 5 % of the target."""
    if bed_kg >= (1.0 - tolerance) * target_kg:
        return True
    return target_kg - bed_kg < min_share * full_kg and bed_kg >= 0.95 * target_kg


def dump_goal(goal: Sequence[float], truck_yaw: float, dx: float, dy: float) -> np.ndarray:
    """The dump goal (x, y, z [m], q [rad]) moved by (dx, dy) [m] of the truck frame."""
    g = np.asarray(goal, dtype=float).copy()
    c, s = math.cos(truck_yaw), math.sin(truck_yaw)
    g[0] += c * dx - s * dy
    g[1] += s * dx + c * dy
    return g
