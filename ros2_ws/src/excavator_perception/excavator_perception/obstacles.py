"""Obstacles around the machine from the planar lasers, heights from stereo (no rclpy).

What the lasers see that is neither the ground, nor the truck, nor the machine is an obstacle:
a pole, a person, anything standing. Each one is reported as an upright cylinder on the ground
(x, y, radius, height) with a ground velocity, as excavator_interfaces/Obstacles carries it.
Everything is in base_link (fixed to the ground: the undercarriage does not move), stamps are
sim time [s].

Pipeline, once per laser cycle (`ObstacleTracker.update`):

1. Selection (`obstacle_mask`): the points come after the machine's self filter
   (machine.MachineModel.self_mask, done by the caller). Points at or below `ground_height`
   (the ground, spilled payload), farther than `max_range` from the swing axis, or inside the
   perceived truck's footprint (truck_model.TruckModel.footprint in the truck frame) grown by
   `truck_margin` are dropped. Without a truck pose the truck is an obstacle like any other.
2. Clustering (`clusters`): Euclidean clustering of the points' horizontal positions: points
   closer than `cluster_gap` are in one cluster (open3d DBSCAN with one point per core, which
   is exactly single linkage); clusters of fewer than `min_points` points are dropped (noise).
   Both scans go in together, so a pole seen by both lasers is one cluster.
3. Cylinder fit (`fit_cylinder`): a laser sees only the near side of a pole or a person, an arc.
   Its width across the line of sight gives a first radius r_w (half the width, plus half a
   beam's spacing for the edges that fall between beams), and the centre behind the arc: the
   arc points of a circle, evenly spaced across the chord, lie on average (pi/4) r in front of
   the centre. A circle fit (algebraic, Kasa, then a few Gauss-Newton steps on the geometric
   distance) replaces both when it is sane: its radius within `fit_tolerance` of r_w's range,
   below `max_radius`, its centre behind the arc, its RMS below `fit_rmse`; on arcs of 0.15 to
   0.5 m poles at 3 to 12 m with 1 cm noise it is within about 1 cm in radius and 2 cm in the
   centre (r_w alone: about 2 cm and 5 cm). The radius then grows to cover every point of the
   cluster (less 3 `range_noise`: the noise alone would grow it). A cluster wider than 2
   `max_radius` (a wall, an unknown truck) is cut along its main axis into pieces of at most
   that width, each fitted so: a planner gets a row of cylinders along it, not one huge one.
4. Tracking: each track is a constant-velocity Kalman filter of its centre, in sim time (white
   acceleration of `accel_noise` [m/s^2], measurement std `position_noise` [m]). Detections are
   associated with the tracks' predicted centres, nearest pairs first, within `gate` [m];
   the rest start new tracks (ids count up from 1 and are never reused). A track unseen for
   more than `timeout` [s] is dropped; one seen fewer than `min_hits` times is not reported.
   The radius is the mean of the fitted ones (the newest weighing at least `radius_smoothing`).
   When sim time goes back (a reset, a replayed bag) every track is forgotten. A track's
   velocity is published only once its centre has been `moving_distance` from where it was
   first seen for `min_hits` updates in a row (then for good); before, it is published still
   (0): a still object's filtered velocity is noise, and the arm hiding a part of it makes
   its centre jump (0.4 m/s was seen, and a still object published moving is taken by the
   protective field for a person). A centre that stays off for longer (the arm hides half of
   a wide object for 0.25 s) still counts as moving.
5. Height: from the newest stereo cloud (base_link, self-filtered), at most `stereo_max_age`
   older than the scans: the points above the ground within the track's footprint (its
   radius plus `stereo_margin`, around where it stood at the cloud's stamp). With at least
   `stereo_min_points` of them, counted from the ground up to the first vertical gap wider
   than `column_gap` (what hangs above a gap, the bucket passing over a low object, is not
   its top), their `height_percentile` percentile plus `height_margin` is the height, unless a
   laser plane has passed over it below that top (then the cloud saw something else), and
   only where both cameras saw above it (`top_in_view`): the point
   `top_view_margin` over that top must lie inside both images, off the machine's masked
   outline in each, with no cloud point as near around it in either. Otherwise a cloud cut
   off by an image's top edge, or by the arm in front of one camera, would say that a tall
   pole is short (seen in the simulator: an 8 m pole behind the boom in the right camera
   gave points up to 1.5 m only). A track keeps the largest height measured. A track never
   measured has `assumed_height` (tall, 10 m by default: nothing plans to lift over an
   obstacle whose top nobody saw), and height_measured false; unless a laser plane higher
   than every echo on it passed over it (its beams aimed at the middle of it went on past
   its far side, `passes_over`): then its top is below that plane, and the plane's height is
   published (height_measured still false: a bound, not a measurement). A low object (1 to
   2 m) seen by the 1.1 m laser under the 1.9 m and 2.4 m planes is 1.9 m high at most.
   What this cannot tell: a top without texture against the sky gives no points, so a pole
   whose upper part is uniform and the sky behind it would be measured too short.

The reported cylinder's radius is grown by `radius_margin`; its centre and velocity are the
filter's at the scans' stamp (predicted, for a track unseen in this cycle).
"""
from dataclasses import dataclass, fields
import math
from typing import List, Optional, Sequence, Tuple

import numpy as np
import open3d as o3d

from .laser import Beams
from .truck_model import TruckModel


@dataclass
class ObstacleConfig:
    """Parameters of the obstacle extraction and tracking. Units: m, s, rad."""

    ground_height: float = 0.3        # [m] points at or below are ground
    max_range: float = 20.0           # [m] points farther from the swing axis are ignored
    truck_margin: float = 0.3         # [m] growth of the truck's footprint: points in it are
    # the truck (its pose is known to a few cm; the margin covers a stale or a moving one)
    cluster_gap: float = 0.3          # [m] points closer than this are one obstacle
    min_points: int = 3               # a cluster needs this many points (fewer: noise)
    max_radius: float = 1.0           # [m] wider clusters are cut into pieces of this radius
    beam_angle: float = math.radians(0.25)  # [rad] the lasers' angular step (edge correction)
    fit_tolerance: float = 0.5        # a circle fit's radius must be within this share of the
    # width's radius range [r_w (1 - tol), r_w (1 + tol)] (plus 5 cm), or the width is used
    fit_rmse: float = 0.05            # [m] a circle fit with a larger RMS is not used
    range_noise: float = 0.01         # [m] std of the lasers' ranges: the radius grows to
    # cover every point of the cluster but those within 3 std outside it
    radius_margin: float = 0.1        # [m] growth of each reported radius
    radius_smoothing: float = 0.2     # least weight of a new radius in a track's mean
    gate: float = 1.0                 # [m] a detection this near a track's prediction is it
    timeout: float = 1.0              # [s] of sim time: a track unseen this long is dropped
    min_hits: int = 3                 # a track is reported once seen this many times
    accel_noise: float = 2.0          # [m/s^2] std of the filter's white acceleration
    position_noise: float = 0.03      # [m] std of a fitted centre
    initial_speed: float = 2.0        # [m/s] std of a new track's velocity
    assumed_height: float = 10.0      # [m] height of an obstacle whose top nobody saw
    stereo_max_age: float = 1.0       # [s] of sim time: older stereo clouds give no height
    stereo_min_points: int = 10       # stereo points over the footprint needed for a height
    stereo_margin: float = 0.2        # [m] growth of the footprint for the stereo points
    height_percentile: float = 100.0  # [%] of the stereo points' heights taken as the top:
    # the highest (an outlier can only make it taller; the voxel filter averages the top away)
    height_margin: float = 0.25       # [m] added to the measured top (in the simulator the
    # cloud's highest point was 0.13 m under a 3 m pole's top at 6 m: matching loses the edge)
    top_view_margin: float = 0.3      # [m] the camera must see this far above the top
    column_gap: float = 0.5           # [m] the stereo points over a footprint count from the
    # ground up to the first vertical gap wider than this: what hangs above a gap (the bucket
    # and its load passing over a low object) is not the obstacle's top
    moving_distance: float = 0.5      # [m] a track's velocity is reported once it has been
    # this far from where it was first seen in min_hits updates in a row; before, 0: a still
    # object's filtered velocity is noise, and jumps when the arm hides a part of it (0.4 m/s
    # was seen); a person walking at 1.4 m/s is moving 0.5 s after it was first seen

    def __post_init__(self) -> None:
        positive = ('max_range', 'cluster_gap', 'max_radius', 'beam_angle', 'fit_rmse', 'gate',
                    'timeout', 'position_noise', 'initial_speed', 'assumed_height', 'column_gap')
        at_least_zero = ('ground_height', 'truck_margin', 'range_noise', 'fit_tolerance',
                         'radius_margin', 'accel_noise', 'stereo_max_age', 'stereo_margin',
                         'height_margin', 'top_view_margin', 'moving_distance')
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f'ObstacleConfig.{f.name} must be a finite number, got {v!r}')
        for name in positive:
            if getattr(self, name) <= 0.0:
                raise ValueError(f'ObstacleConfig.{name} must be > 0, got {getattr(self, name)}')
        for name in at_least_zero:
            if getattr(self, name) < 0.0:
                raise ValueError(f'ObstacleConfig.{name} must be >= 0, got '
                                 f'{getattr(self, name)}')
        for name in ('min_points', 'min_hits', 'stereo_min_points'):
            v = getattr(self, name)
            if int(v) != v or v < 1:
                raise ValueError(f'ObstacleConfig.{name} must be an integer >= 1, got {v}')
        if not 0.0 < self.radius_smoothing <= 1.0:
            raise ValueError('ObstacleConfig.radius_smoothing must be in (0, 1], got '
                             f'{self.radius_smoothing}')
        if not 0.0 <= self.height_percentile <= 100.0:
            raise ValueError('ObstacleConfig.height_percentile must be in [0, 100], got '
                             f'{self.height_percentile}')


@dataclass
class Detection:
    """One cylinder fitted to one cluster (or one piece of a wide one), not yet tracked."""

    x: float                          # [m] centre
    y: float                          # [m]
    radius: float                     # [m] as fitted (no margin)
    points: int                       # laser points it was fitted to
    circle_fit: bool                  # True: the circle fit; False: the width's fallback
    top_seen: float = 0.0             # [m] the highest laser echo on it (a laser plane's height)


@dataclass
class CameraView:
    """One camera of the stereo pair: what it could see, for the check of a measured top."""

    fx: float                         # [px]
    fy: float                         # [px]
    cx: float                         # [px]
    cy: float                         # [px]
    width: int                        # [px]
    height: int                       # [px]
    pos: np.ndarray                   # (3,) optical frame origin in base_link [m]
    rot: np.ndarray                   # (3, 3) columns: optical x right, y down, z forward
    hidden: Optional[np.ndarray] = None  # (height, width) bool: pixels the machine hid (its
    # own outline, masked out of the image before matching); None: nothing hidden


@dataclass
class StereoCloud:
    """A stereo cloud in base_link (self-filtered) and the cameras that made it."""

    t: float                          # [s] sim time of the images
    points: np.ndarray                # (N, 3) [m]
    cameras: Sequence[CameraView]     # both cameras: a point is in the cloud only if both saw it


@dataclass
class Obstacle:
    """A reported obstacle: an upright cylinder on the ground, in base_link."""

    id: int
    x: float                          # [m] centre at the update's stamp
    y: float                          # [m]
    radius: float                     # [m] grown by radius_margin
    height: float                     # [m] top above the ground
    height_measured: bool             # False: height is assumed_height
    vx: float                         # [m/s]
    vy: float                         # [m/s]
    hits: int                         # cycles it was seen in
    last_seen: float                  # [s] sim time of its last detection


@dataclass
class Track:
    """One tracked obstacle: the filter's state and what was measured of it."""

    id: int
    t: float                          # [s] sim time of the state
    state: List[float]                # x, y, vx, vy [m, m/s]
    cov: List[float]                  # p_xx, p_xv, p_vv [m^2, m^2/s, m^2/s^2] of each axis:
    # x and y have the same noises and measurement times, so one 2 x 2 covariance serves both
    radius: float                     # [m] mean fitted radius
    hits: int = 1
    first_seen: float = 0.0           # [s]
    last_seen: float = 0.0            # [s]
    height: Optional[float] = None    # [m] largest measured top; None: never measured
    top_seen: float = 0.0             # [m] the highest laser plane that hit it
    below: Optional[float] = None     # [m] a laser plane that passed over it: its top is lower
    stereo_t: Optional[float] = None  # [s] stamp of the last stereo cloud looked at
    anchor: Tuple[float, float] = (0.0, 0.0)  # [m] where it was first seen
    away: int = 0                     # updates in a row it has been moving_distance away
    moving: bool = False              # it was, min_hits updates in a row


def _points(points: np.ndarray, name: str, dims: int = 3) -> np.ndarray:
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != dims:
        raise ValueError(f'{name} must be an (N, {dims}) array of positions [m], got shape '
                         f'{p.shape}')
    if not np.all(np.isfinite(p)):
        bad = int((~np.isfinite(p).all(axis=1)).sum())
        raise ValueError(f'{name} has {bad} non-finite rows (NaN or inf); pass echoes only '
                         '(laser.Beams.points)')
    return p


def _pose(truck) -> Optional[Tuple[float, float, float]]:
    if truck is None:
        return None
    try:
        x, y, yaw = (float(v) for v in truck)
    except (TypeError, ValueError):
        raise ValueError(f'truck must be None or (x [m], y [m], yaw [rad]), got {truck!r}') \
            from None
    if not all(map(math.isfinite, (x, y, yaw))):
        raise ValueError(f'truck pose must be finite, got ({x}, {y}, {yaw})')
    return x, y, yaw


def in_footprint(points: np.ndarray, truck: Tuple[float, float, float], footprint: np.ndarray,
                 margin: float) -> np.ndarray:
    """Mask of points (N, >= 2) [m] over a truck's footprint at (x, y, yaw), grown by margin."""
    x, y, yaw = truck
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = points[:, 0] - x, points[:, 1] - y
    u, v = c * dx + s * dy, -s * dx + c * dy
    fp = np.asarray(footprint, dtype=float)
    return ((u >= fp[0, 0] - margin) & (u <= fp[0, 1] + margin)
            & (v >= fp[1, 0] - margin) & (v <= fp[1, 1] + margin))


def obstacle_mask(points: np.ndarray, truck: Optional[Tuple[float, float, float]],
                  footprint: np.ndarray, cfg: ObstacleConfig,
                  zones: Optional[np.ndarray] = None) -> np.ndarray:
    """Points (N, 3) that may be an obstacle: above the ground, within range, off the truck,
    outside the dig zones (zones: (K, 3) circles x, y, radius [m]: the soil the machine digs,
    which the site keeps people out of; what the lasers see there is soil)."""
    keep = (points[:, 2] > cfg.ground_height) & \
        (np.hypot(points[:, 0], points[:, 1]) <= cfg.max_range)
    if zones is not None and len(zones) and keep.any():
        for x, y, r in np.asarray(zones, dtype=float).reshape(-1, 3):
            keep &= np.hypot(points[:, 0] - x, points[:, 1] - y) > r
    if truck is not None and keep.any():
        keep[keep] = ~in_footprint(points[keep], truck, footprint, cfg.truck_margin)
    return keep


def clusters(xy: np.ndarray, gap: float, min_points: int) -> List[np.ndarray]:
    """Euclidean clusters of horizontal positions (N, 2) [m]: index arrays, largest first.

    Points closer than `gap` share a cluster (single linkage: open3d DBSCAN where every point
    is a core point); clusters smaller than `min_points` are left out.
    """
    if len(xy) == 0:
        return []
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(
        np.column_stack([xy, np.zeros(len(xy))])))
    labels = np.asarray(pcd.cluster_dbscan(eps=gap, min_points=1))
    order = np.argsort(labels, kind='stable')
    cuts = np.nonzero(np.diff(labels[order]))[0] + 1
    out = [idx for idx in np.split(order, cuts) if len(idx) >= min_points]
    return sorted(out, key=len, reverse=True)


def circle_fit(xy: np.ndarray, iterations: int = 4) -> Optional[Tuple[np.ndarray, float, float]]:
    """(centre (2,), radius, RMS) of a least-squares circle through points (N, 2), or None.

    Kasa's algebraic fit (closed form on the centred points) starts Gauss-Newton steps on the
    geometric distance |p - c| - r (3 x 3 normal equations), until a step is below 0.1 mm.
    """
    n_pts = len(xy)
    if n_pts < 3:
        return None
    m = xy.mean(axis=0)
    p = xy - m  # centred: better conditioned, and sum x = sum y = 0
    x, y = p[:, 0], p[:, 1]
    z = x * x + y * y
    sxx, syy, sxy = float(x @ x), float(y @ y), float(x @ y)
    det = sxx * syy - sxy * sxy
    if not det > 1e-12:
        return None  # collinear or coincident points
    bx, by = 0.5 * float(x @ z), 0.5 * float(y @ z)
    cx, cy = (syy * bx - sxy * by) / det, (sxx * by - sxy * bx) / det
    r2 = float(z.mean()) + cx * cx + cy * cy
    if not (math.isfinite(r2) and r2 > 0.0):
        return None
    r = math.sqrt(r2)
    for _ in range(iterations):
        dx, dy = x - cx, y - cy
        dist = np.sqrt(dx * dx + dy * dy)
        if dist.min() < 1e-9:
            return None
        ux, uy = dx / dist, dy / dist
        res = dist - r
        # J = -[ux, uy, 1]: (J^T J) step = -J^T res, a symmetric 3 x 3 solved by Cramer's rule.
        a, b, c = float(ux @ ux), float(ux @ uy), float(ux.sum())
        d, e, f = float(uy @ uy), float(uy.sum()), float(n_pts)
        g, h, k = float(ux @ res), float(uy @ res), float(res.sum())
        c00, c01, c02 = d * f - e * e, c * e - b * f, b * e - c * d
        det3 = a * c00 + b * c01 + c * c02
        if not abs(det3) > 1e-12:
            return None
        s0 = (g * c00 + h * c01 + k * c02) / det3
        s1 = (g * c01 + h * (a * f - c * c) + k * (b * c - a * e)) / det3
        s2 = (g * c02 + h * (b * c - a * e) + k * (a * d - b * b)) / det3
        cx, cy, r = cx + s0, cy + s1, r + s2
        if not (math.isfinite(cx) and math.isfinite(cy) and math.isfinite(r)) or r <= 0.0:
            return None
        if max(abs(s0), abs(s1), abs(s2)) < 1e-4:
            break
    dx, dy = x - cx, y - cy
    res = np.sqrt(dx * dx + dy * dy) - r
    return m + (cx, cy), float(r), float(math.sqrt(float(res @ res) / n_pts))


def fit_cylinder(xy: np.ndarray, eye: np.ndarray, cfg: ObstacleConfig,
                 beam_angle: Optional[float] = None) -> Detection:
    """The upright cylinder behind the visible arc `xy` (N, 2) [m] seen from `eye` (2,) [m].

    See the module's docstring (3.). The radius covers every point of the arc.
    """
    beam = cfg.beam_angle if beam_angle is None else beam_angle
    m = xy.mean(axis=0)
    los = m - eye
    dist = float(np.linalg.norm(los))
    u = los / dist if dist > 1e-9 else np.array([1.0, 0.0])
    n = np.array([-u[1], u[0]])
    across = (xy - m) @ n
    depth = (xy - m) @ u
    lo, hi = float(across.min()), float(across.max())
    r_w = 0.5 * (hi - lo) + 0.5 * dist * beam
    centre = m + n * 0.5 * (lo + hi) + u * (float(depth.mean()) + 0.25 * math.pi * r_w)
    radius = r_w
    used_fit = False
    fit = circle_fit(xy)
    if fit is not None:
        c, r, rms = fit
        tol = cfg.fit_tolerance
        if (r_w * (1.0 - tol) - 0.05 <= r <= r_w * (1.0 + tol) + 0.05 and r <= cfg.max_radius
                and rms <= cfg.fit_rmse and (c - m) @ u > 0.0):
            centre, radius, used_fit = c, r, True
    farthest = float(np.linalg.norm(xy - centre, axis=1).max())
    radius = max(radius, farthest - 3.0 * cfg.range_noise)
    return Detection(float(centre[0]), float(centre[1]), float(radius), len(xy), used_fit)


def split_wide(xy: np.ndarray, max_radius: float) -> List[np.ndarray]:
    """Index arrays that cut a cluster (N, 2) along its main axis into pieces at most
    2 max_radius [m] long (the whole cluster when it is short enough)."""
    if len(xy) < 2:
        return [np.arange(len(xy))]
    d = xy - xy.mean(axis=0)
    _, _, vt = np.linalg.svd(d, full_matrices=False)
    s = d @ vt[0]
    length = float(s.max() - s.min())
    pieces = int(math.ceil(length / (2.0 * max_radius) - 1e-9))
    if pieces <= 1:
        return [np.arange(len(xy))]
    k = np.minimum(((s - s.min()) / length * pieces).astype(int), pieces - 1)
    return [np.nonzero(k == i)[0] for i in range(pieces) if np.any(k == i)]


def detect(points: np.ndarray, eyes: np.ndarray, truck: Optional[Tuple[float, float, float]],
           footprint: np.ndarray, cfg: ObstacleConfig,
           beam_angle: Optional[float] = None,
           zones: Optional[np.ndarray] = None) -> List[Detection]:
    """The cylinders of one laser cycle: points (N, 3) [m] in base_link after the self filter,
    the lasers' positions `eyes` (K, 3) [m], the truck's (x, y, yaw) or None, the dig zones
    (obstacle_mask)."""
    keep = obstacle_mask(points, truck, footprint, cfg, zones)
    xy = points[keep, :2]
    zs = points[keep, 2]
    eyes_xy = eyes[:, :2]
    out: List[Detection] = []
    for idx in clusters(xy, cfg.cluster_gap, cfg.min_points):
        c_xy = xy[idx]
        extent = np.ptp(c_xy, axis=0)
        parts = (split_wide(c_xy, cfg.max_radius) if np.hypot(*extent) > 2.0 * cfg.max_radius
                 else [np.arange(len(c_xy))])
        for part in parts:
            p = c_xy[part]
            if len(p) < min(cfg.min_points, 2):
                continue
            eye = eyes_xy[np.argmin(np.linalg.norm(eyes_xy - p.mean(axis=0), axis=1))]
            det = fit_cylinder(p, eye, cfg, beam_angle)
            det.top_seen = float(np.max(zs[idx][part]))
            out.append(det)
    return out


def passes_over(scan: Tuple[np.ndarray, np.ndarray, np.ndarray], x: float, y: float,
                radius: float, min_beams: int = 2) -> bool:
    """Did this laser's plane pass over a cylinder at (x, y) of radius [m]? scan: the laser's
    origin (3,), unit beam directions (N, 3) and ranges (N,) [m] (inf: no echo). True when at
    least min_beams of its beams aim at the middle of the cylinder (within 0.7 of its angular
    half-width) and every one of them went on past it (no echo short of its far side)."""
    origin, dirs, ranges = scan
    dx, dy = x - origin[0], y - origin[1]
    dist = math.hypot(dx, dy)
    if dist <= radius:
        return False
    half = math.asin(min(1.0, 0.7 * radius / dist))
    ang = np.arctan2(dirs[:, 1], dirs[:, 0])
    off = np.abs((ang - math.atan2(dy, dx) + math.pi) % (2.0 * math.pi) - math.pi)
    aimed = off <= half
    return int(np.count_nonzero(aimed)) >= min_beams and \
        bool(np.all(ranges[aimed] > dist + radius))


def project(camera: CameraView,
            points: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixel coordinates u, v [px] and optical depth z [m] of points (N, 3) in base_link."""
    local = (np.asarray(points, dtype=float).reshape(-1, 3) - camera.pos) @ camera.rot
    z = local[:, 2]
    with np.errstate(divide='ignore', invalid='ignore'):
        u = camera.fx * local[:, 0] / z + camera.cx
        v = camera.fy * local[:, 1] / z + camera.cy
    return u, v, z


def top_in_view(cameras: Sequence[CameraView], point: np.ndarray,
                cloud: Optional[np.ndarray] = None, window: int = 3,
                near_margin: float = 0.5, projected: Optional[list] = None) -> bool:
    """Could both cameras see the place `point` (3,) [m, base_link], with nothing in front?

    For every camera: it lies in front of it and inside its image, no pixel within `window`
    [px] of it was hidden by the machine, and no point of the `cloud` (N, 3) [m] projects
    within `window` of it nearer than its depth plus `near_margin` [m] (something in front,
    or the obstacle going on upwards). A place that either camera did not see says nothing:
    the cloud holds only what both saw. `projected`: a list, one entry per camera, that keeps
    the cloud's projections between calls for the same cloud (None entries are filled in).
    """
    if not cameras:
        return False
    for k, cam in enumerate(cameras):
        u, v, z = (float(a[0]) for a in project(cam, point))
        if z <= 0.1 or not (0.0 <= u < cam.width and 0.0 <= v < cam.height):
            return False
        iu, iv = int(u), int(v)
        if cam.hidden is not None and cam.hidden[max(iv - window, 0):iv + window + 1,
                                                 max(iu - window, 0):iu + window + 1].any():
            return False
        if cloud is not None and len(cloud):
            if projected is None:
                cu, cv, cz = project(cam, cloud)
            else:
                while len(projected) <= k:
                    projected.append(None)
                if projected[k] is None:
                    projected[k] = project(cam, cloud)
                cu, cv, cz = projected[k]
            if np.any((np.abs(cu - u) <= window) & (np.abs(cv - v) <= window) & (cz > 0.1)
                      & (cz < z + near_margin)):
                return False
    return True


class ObstacleTracker:
    """Obstacles from successive laser cycles; keeps the tracks between calls.

    One instance per thread of use (it holds no lock): the estimator node calls it from its
    laser thread and guards the stereo thread's look at it with a lock of its own.
    """

    def __init__(self, config: Optional[ObstacleConfig] = None,
                 truck: Optional[TruckModel] = None, footprint: Optional[np.ndarray] = None):
        self.cfg = config if config is not None else ObstacleConfig()
        if footprint is None:
            footprint = (truck if truck is not None else TruckModel()).footprint
        fp = np.asarray(footprint, dtype=float)
        if fp.shape != (2, 2) or not np.all(np.isfinite(fp)) or np.any(fp[:, 1] <= fp[:, 0]):
            raise ValueError('footprint must be [[x_min, x_max], [y_min, y_max]] [m] in the '
                             f'truck frame with min < max, got {fp.tolist()}')
        self.footprint = fp
        self.tracks: List[Track] = []
        self.t: Optional[float] = None
        self._next_id = 1
        self.last_detections: List[Detection] = []
        self.zones = np.zeros((0, 3))   # dig zones (obstacle_mask): x, y, radius [m]

    def reset(self) -> None:
        """Forget every track (ids keep counting up)."""
        self.tracks = []
        self.t = None
        self.last_detections = []

    # --- the filter -------------------------------------------------------------------------
    def _predict(self, tr: Track, t: float) -> None:
        """Constant velocity to t, with white acceleration (per axis, scalar arithmetic)."""
        dt = t - tr.t
        if dt <= 0.0:
            return
        q = self.cfg.accel_noise ** 2
        x, y, vx, vy = tr.state
        pxx, pxv, pvv = tr.cov
        tr.state = [x + vx * dt, y + vy * dt, vx, vy]
        tr.cov = [pxx + 2.0 * dt * pxv + dt * dt * pvv + q * dt ** 4 / 4.0,
                  pxv + dt * pvv + q * dt ** 3 / 2.0, pvv + q * dt * dt]
        tr.t = t

    def _correct(self, tr: Track, zx: float, zy: float) -> None:
        """Kalman update with a measured centre (zx, zy) [m]."""
        pxx, pxv, pvv = tr.cov
        s = pxx + self.cfg.position_noise ** 2
        kx, kv = pxx / s, pxv / s
        x, y, vx, vy = tr.state
        ex, ey = zx - x, zy - y
        tr.state = [x + kx * ex, y + kx * ey, vx + kv * ex, vy + kv * ey]
        tr.cov = [(1.0 - kx) * pxx, (1.0 - kx) * pxv, pvv - kv * pxv]

    def _new_track(self, det: Detection, t: float) -> Track:
        tr = Track(self._next_id, t, [det.x, det.y, 0.0, 0.0],
                   [self.cfg.position_noise ** 2, 0.0, self.cfg.initial_speed ** 2], det.radius,
                   first_seen=t, last_seen=t, anchor=(det.x, det.y))
        self._next_id += 1
        return tr

    # --- one cycle ---------------------------------------------------------------------------
    def update(self, t: float, points: np.ndarray, eyes: Sequence[Sequence[float]],
               truck=None, stereo: Optional[StereoCloud] = None,
               beam_angle: Optional[float] = None,
               scans: Optional[Sequence[Tuple[np.ndarray, np.ndarray, np.ndarray]]] = None
               ) -> List[Obstacle]:
        """Take one laser cycle and return the obstacles to report at `t`.

        t: [s] sim time of the scans. points: (N, 3) [m] laser echoes in base_link after the
        machine's self filter. eyes: the lasers' positions (K, 3) [m] (K >= 1). truck: the
        perceived truck's (x [m], y [m], yaw [rad]) in base_link, or None. stereo: the newest
        stereo cloud, or None. beam_angle: [rad] the scans' angular step (None: the config's).
        scans: each laser's (origin (3,), beam directions (N, 3), ranges (N,) [m], inf: no
        echo), or None: a laser plane higher than every echo on a track that passes over it
        bounds its top (passes_over), so that a low object is not taken as tall.
        """
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f't must be a finite sim time [s], got {t}')
        pts = _points(points, 'points')
        eye = _points(np.atleast_2d(np.asarray(eyes, dtype=float)), 'eyes')
        if len(eye) == 0:
            raise ValueError('eyes must hold at least one laser position')
        pose = _pose(truck)
        if beam_angle is not None and not (math.isfinite(beam_angle) and beam_angle > 0.0):
            raise ValueError(f'beam_angle must be a finite angle > 0 [rad], got {beam_angle}')
        if stereo is not None:
            if not isinstance(stereo, StereoCloud):
                raise ValueError(f'stereo must be a StereoCloud or None, got {type(stereo)}')
            if not math.isfinite(float(stereo.t)):
                raise ValueError(f'stereo.t must be a finite sim time [s], got {stereo.t}')
            _points(stereo.points, 'stereo.points')
        if self.t is not None and t < self.t:
            self.reset()  # sim time went back: a reset or a replayed bag
        self.t = t
        cfg = self.cfg
        dets = detect(pts, eye, pose, self.footprint, cfg, beam_angle, self.zones)
        self.last_detections = dets
        for tr in self.tracks:
            self._predict(tr, t)
        # Nearest pairs first, within the gate.
        pairs = []
        for i, tr in enumerate(self.tracks):
            for j, d in enumerate(dets):
                dist = math.hypot(d.x - tr.state[0], d.y - tr.state[1])
                if dist <= cfg.gate:
                    pairs.append((dist, i, j))
        pairs.sort()
        used_t, used_d = set(), set()
        for _, i, j in pairs:
            if i in used_t or j in used_d:
                continue
            used_t.add(i)
            used_d.add(j)
            tr, d = self.tracks[i], dets[j]
            self._correct(tr, d.x, d.y)
            tr.hits += 1
            tr.last_seen = t
            tr.top_seen = max(tr.top_seen, d.top_seen)
            if tr.below is not None and tr.top_seen >= tr.below - 1e-6:
                tr.below = None          # a plane it was under has hit it since
            w = max(1.0 / tr.hits, cfg.radius_smoothing)
            tr.radius = (1.0 - w) * tr.radius + w * d.radius
            if not tr.moving:
                away = math.hypot(tr.state[0] - tr.anchor[0], tr.state[1] - tr.anchor[1])
                tr.away = tr.away + 1 if away > cfg.moving_distance else 0
                tr.moving = tr.away >= cfg.min_hits
        self.tracks = [tr for tr in self.tracks if t - tr.last_seen <= cfg.timeout]
        for j, d in enumerate(dets):
            if j not in used_d:
                self.tracks.append(self._new_track(d, t))
        if stereo is not None and 0.0 <= t - stereo.t <= cfg.stereo_max_age:
            self._heights(stereo, pose)
        for scan in scans or ():
            z = float(scan[0][2])
            for tr in self.tracks:
                if tr.last_seen == t and z > tr.top_seen + 0.1 and \
                        (tr.below is None or z < tr.below) and \
                        passes_over(scan, tr.state[0], tr.state[1], tr.radius):
                    tr.below = z
        return self.reported()

    def reported(self) -> List[Obstacle]:
        """The tracks seen at least min_hits times, as obstacles at the last update's stamp."""
        cfg = self.cfg
        out = []
        for tr in self.tracks:
            if tr.hits < cfg.min_hits:
                continue
            measured = tr.height is not None
            height = tr.height if measured else (tr.below if tr.below is not None
                                                 else cfg.assumed_height)
            vx, vy = (float(tr.state[2]), float(tr.state[3])) if tr.moving else (0.0, 0.0)
            out.append(Obstacle(tr.id, float(tr.state[0]), float(tr.state[1]),
                                tr.radius + cfg.radius_margin, height, measured, vx, vy,
                                tr.hits, tr.last_seen))
        return out

    def unmeasured(self) -> List[Tuple[float, float, float]]:
        """(x, y, radius) [m] of the reported tracks without a measured height: where a stereo
        cloud would be worth making."""
        return [(float(tr.state[0]), float(tr.state[1]), tr.radius + self.cfg.radius_margin)
                for tr in self.tracks if tr.hits >= self.cfg.min_hits and tr.height is None]

    # --- heights from stereo ----------------------------------------------------------------
    def _heights(self, stereo: StereoCloud, truck: Optional[Tuple[float, float, float]]) -> None:
        cfg = self.cfg
        everything = np.asarray(stereo.points, dtype=float)
        cloud = everything[everything[:, 2] > cfg.ground_height]
        if truck is not None and len(cloud):
            cloud = cloud[~in_footprint(cloud, truck, self.footprint, cfg.truck_margin)]
        projected: list = []  # the cloud in each camera, made once for every track
        for tr in self.tracks:
            if tr.stereo_t == stereo.t:
                continue  # this cloud was looked at already
            tr.stereo_t = stereo.t
            age = tr.t - stereo.t
            cx, cy = tr.state[0] - tr.state[2] * age, tr.state[1] - tr.state[3] * age
            r = tr.radius + cfg.stereo_margin
            near = np.hypot(cloud[:, 0] - cx, cloud[:, 1] - cy) <= r
            if int(near.sum()) < cfg.stereo_min_points:
                continue
            column = np.sort(cloud[near, 2])
            gaps = np.nonzero(np.diff(column) > cfg.column_gap)[0]
            if len(gaps):
                column = column[:gaps[0] + 1]   # what hangs above the first gap is not it
                if len(column) < cfg.stereo_min_points:
                    continue
            top = float(np.percentile(column, cfg.height_percentile))
            if tr.below is not None and top > tr.below:
                continue  # a laser plane passed over it since: the cloud saw something else
            if not top_in_view(stereo.cameras, np.array([cx, cy, top + cfg.top_view_margin]),
                               everything, projected=projected):
                continue  # an image's edge, the machine or something in front hides it
            h = top + cfg.height_margin
            tr.height = h if tr.height is None else max(tr.height, h)


# --- synthetic scans (tests, benchmarks) ------------------------------------------------------
def cast_scan(eye: Sequence[float], cylinders: Sequence[Sequence[float]],
              truck: Optional[Tuple[float, float, float]] = None,
              model: Optional[TruckModel] = None, angle_min: float = -math.pi,
              angle_max: float = math.pi, angle_increment: float = math.radians(0.25),
              range_max: float = 30.0, noise: float = 0.01,
              rng: Optional[np.random.Generator] = None, beams: bool = False):
    """Echoes (M, 3) [m] of a planar laser at `eye` (x, y, z) scanning parallel to the ground
    (angles about z from base_link's x axis) among upright cylinders (x, y, radius, height)
    and, if given, the truck `model` at (x, y, yaw); Gaussian range noise `noise` [m].
    With `beams`, every beam as a laser.Beams (no echo: +inf), as the truck fit takes them."""
    rng = rng if rng is not None else np.random.default_rng(0)
    eye = np.asarray(eye, dtype=float)
    a = np.arange(angle_min, angle_max + 1e-12, angle_increment)
    dirs = np.column_stack([np.cos(a), np.sin(a), np.zeros(len(a))])
    hit = np.full(len(a), np.inf)
    for cx, cy, r, h in cylinders:
        if eye[2] > h:
            continue
        oc = eye[:2] - (cx, cy)
        b = dirs[:, :2] @ oc
        disc = b * b - (oc @ oc - r * r)
        ok = disc >= 0.0
        t = np.where(ok, -b - np.sqrt(np.where(ok, disc, 0.0)), np.inf)
        t[t <= 0.0] = np.inf
        hit = np.minimum(hit, t)
    if truck is not None:
        if model is None:
            raise ValueError('cast_scan: a truck pose needs its TruckModel')
        x, y, yaw = truck
        c, s = math.cos(yaw), math.sin(yaw)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        local_eye = (eye - (x, y, 0.0)) @ rot
        hit = np.minimum(hit, model.cast(local_eye[None, :], dirs @ rot))
    echo = np.isfinite(hit) & (hit <= range_max)
    hit[echo] += rng.normal(0.0, noise, int(echo.sum()))
    hit[~echo] = np.inf
    if beams:
        return Beams(0.0, '', eye.copy(), dirs, hit, echo)
    return eye + dirs[echo] * hit[echo, None]
