"""The truck's pose from laser beams or a stereo cloud in base_link (no rclpy).

Pipeline, the same for both sensors where it can be:

1. Ground and range: points below `ground_height` (the ground, the spilled payload) or above
   `max_height`, or farther than `max_range` from the swing axis, are dropped. The machine's own
   points (arm, bucket, payload) are removed before this, by machine.MachineModel.self_mask.
2. Segmentation: DBSCAN (open3d) on the points' horizontal positions; clusters that fit within
   the truck's footprint are grouped (an arm in front of the truck can split it in two). A pole
   or a person beside the truck joins its group and spoils every fit; when no fit passes, the
   fit is tried once more without the round clusters (a circle of at most `round_radius` fits
   them within `round_rmse`; the truck's faces and corners are not round).
3. Global hypotheses, when there is no usable prior: RANSAC (open3d segment_plane) finds the
   dominant vertical plane, which is one of the truck's faces; its direction gives four yaws
   (0, 90, 180, 270 deg from it) and, for each, the cluster's extent in those axes gives the
   truck's origin (its side towards the sensor is its near face).
4. Refinement: ICP (open3d registration_icp) of the points against the model points that the
   sensor can see from where it is (truck_model ray casting), coarse to fine. Lasers use
   point-to-point against the cross-section outline at each scan plane's height (a planar scan
   leaves height, roll and pitch unobserved otherwise); stereo uses point-to-plane with a
   Tukey kernel against the surface. The result is projected onto the ground: x, y, yaw (and,
   for stereo, the height of the truck's frame).
5. Score and checks: inliers, RMS, and the rays that pass through where the model would
   stand (free-space violations: a wrong pose is seen through): for the lasers every beam,
   echo or not; for stereo every pixel whose measured depth lies beyond a visible model
   point. The best hypothesis is kept only if it passes every check; otherwise nothing is
   reported, with the reason.
6. Covariance of x, y, yaw: sigma^2 (J^T J)^-1 of the point-to-plane residuals of the inliers
   (each inlier's model normal), sigma the fit's RMS (at least the sensor's noise), inflated by
   n / cells for the correlation between neighbouring points (one independent point per
   occupied cell of `corr_length`), plus a floor. A partly hidden truck covers fewer cells, or
   only some of its faces, so its covariance is larger.
7. Ambiguity: when another pose, distinct from the best, explains the points about as well
   (a short straight piece of wall fits a truck along it or across it), nothing is reported.
   A fit that starts from the previous estimate (tracking) is not searched for rivals: it
   carries on an unambiguous first fit through a partial occlusion, as long as it stays
   within `prior_gate` of that estimate (a truck does not jump between two scans).
"""
from dataclasses import dataclass, field, replace
import math
from typing import List, Optional, Sequence, Tuple, Union

import numpy as np
import open3d as o3d

from .laser import Beams
from .obstacles import circle_fit
from .truck_model import TruckModel

reg = o3d.pipelines.registration


@dataclass
class DepthView:
    """A depth image as free-space evidence: what a camera saw along each pixel's ray."""

    fx: float
    fy: float
    cx: float
    cy: float
    pos: np.ndarray           # (3,) optical frame origin in base_link [m]
    rot: np.ndarray           # (3, 3) optical frame axes in base_link
    depth: np.ndarray         # (H, W) [m] optical z; NaN where nothing was measured


FreeSpace = Union[Beams, DepthView]


@dataclass
class FitConfig:
    """Parameters of one sensor's fit. Units: m, rad."""

    ground_height: float = 0.3        # [m] points at or below are ground
    max_height: float = 4.0           # [m] points above cannot be the truck (its top is 2.8 m)
    max_range: float = 20.0           # [m] horizontal distance from the swing axis
    cluster_eps: float = 0.5          # [m] DBSCAN neighbourhood
    cluster_min_points: int = 5       # DBSCAN core points (cells when cluster_cell > 0)
    cluster_cell: float = 0.0         # [m] bin the points into cells first (0: do not)
    min_points: int = 30              # inliers needed for a fit
    min_extent: float = 0.0           # [m] a cluster must span this much (horizontally)
    inlier_distance: float = 0.05     # [m] a point this close to the model is an inlier
    min_fitness: float = 0.85         # share of the cluster's points that must be inliers
    max_rmse: float = 0.03            # [m] inlier RMS
    max_violations: float = 0.03      # share of the model-hitting beams that see through it
    violation_margin: float = 0.15    # [m] a beam this much longer than the model's range
    violation_growth: float = 0.0     # [1/m] ... plus this times the range squared (stereo)
    max_position_std: float = 0.25    # [m] a fit more uncertain than this is not reported
    max_z_offset: float = 0.1         # [m] 3D fits: the truck frame must be this near the ground
    max_yaw_std: float = math.radians(3.0)  # [rad]
    # Coarse-to-fine ICP stages: correspondence distance [m], voxel of the data points [m] (0:
    # all of them), spacing of the model's samples [m]. The last stage repeats until it
    # moves the pose less than 1 mm and 0.01 deg (at most `final_repeats` times).
    icp_stages: Tuple[Tuple[float, float, float], ...] = (
        (0.6, 0.0, 0.02), (0.2, 0.0, 0.01), (0.06, 0.0, 0.01))
    icp_iterations: int = 30
    final_repeats: int = 3
    point_to_plane: bool = False      # True for 3D clouds (stereo), False for planar scans
    prescore_distance: float = 0.1    # [m] inlier distance that ranks the global hypotheses
    refine_best: int = 4              # global hypotheses refined to the end, best first
    extent_percentile: float = 0.0    # [%] the cluster's extent runs from this percentile up
    prior_radius: float = 1.0         # [m] a prior within this of the cluster seeds the fit
    prior_gate: Tuple[float, float] = (0.5, math.radians(10.0))  # [m, rad] a fit seeded by a
    # prior that ends farther from it did not track the same truck: search from scratch
    sigma_floor: float = 0.01         # [m] the sensor's noise: the least RMS assumed
    corr_length: float = 0.25         # [m] errors of points closer than this are correlated:
    # the fit counts one independent point per occupied cell of this size
    cov_floor: Tuple[float, float, float] = (1e-6, 1e-6, 1e-7)  # [m^2, m^2, rad^2]
    ransac_distance: float = 0.04     # [m] RANSAC plane inlier distance
    ransac_iterations: int = 300
    round_radius: float = 1.0         # [m] a cluster that a circle of at most this radius fits
    round_rmse: float = 0.02          # [m] ... within this RMS is round: a pole, a person, a low
    # object beside the truck (the truck's faces are flat). When the truck's fit fails, it is
    # tried again without the round clusters (0: never)
    seed: int = 7


def laser_config(**kw) -> FitConfig:
    return replace(FitConfig(), **kw)


def stereo_config(**kw) -> FitConfig:
    base = FitConfig(min_points=400, min_extent=3.0, inlier_distance=0.15, min_fitness=0.8,
                     max_rmse=0.09,
                     icp_stages=((0.8, 0.2, 0.1), (0.3, 0.12, 0.06), (0.15, 0.08, 0.04)),
                     icp_iterations=20, final_repeats=2, point_to_plane=True,
                     max_violations=0.1, violation_margin=0.2, violation_growth=0.005,
                     prescore_distance=0.25, max_height=3.0, extent_percentile=2.0,
                     refine_best=2,
                     sigma_floor=0.03, corr_length=0.4, ransac_distance=0.06, cluster_eps=0.35,
                     round_rmse=0.06,
                     cluster_min_points=3, cluster_cell=0.15, max_position_std=0.3,
                     max_yaw_std=math.radians(5.0), cov_floor=(6e-4, 6e-4, 3e-5))
    return replace(base, **kw)


@dataclass
class Estimate:
    """The truck's pose in base_link, with what the fit saw."""

    x: float                          # [m] truck frame origin
    y: float                          # [m]
    yaw: float                        # [rad]
    z: float                          # [m] height of the truck frame (0: on the ground)
    cov: np.ndarray                   # (3, 3) covariance of x, y, yaw [m^2, m rad, rad^2]
    z_var: float                      # [m^2] variance of z
    stamp: float = 0.0                # [s] sim time of the data
    source: str = ''                  # 'lasers', 'stereo' or 'fused'
    fitness: float = 0.0              # share of the cluster's points that are inliers
    rmse: float = 0.0                 # [m] inlier RMS
    inliers: int = 0
    points: int = 0                   # points in the cluster
    violations: int = 0               # beams that see through the model
    expected: int = 0                 # beams that should hit the model
    hypotheses: int = 0               # ICP runs this estimate took
    used_prior: bool = False
    notes: List[str] = field(default_factory=list)

    @property
    def std(self) -> np.ndarray:
        return np.sqrt(np.maximum(np.diag(self.cov), 0.0))


def wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def pose_matrix(x: float, y: float, yaw: float, z: float = 0.0) -> np.ndarray:
    """4x4 transform of the truck frame in base_link."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0, x], [s, c, 0.0, y], [0.0, 0.0, 1.0, z], [0.0, 0.0, 0.0, 1.0]])


def ground_pose(T: np.ndarray) -> Tuple[float, float, float, float]:
    """(x, y, yaw, z) of a 4x4 transform, projected onto yaw only."""
    return float(T[0, 3]), float(T[1, 3]), math.atan2(T[1, 0], T[0, 0]), float(T[2, 3])


def _cloud(points: np.ndarray, normals: Optional[np.ndarray] = None) -> o3d.geometry.PointCloud:
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=float)))
    if normals is not None:
        pcd.normals = o3d.utility.Vector3dVector(np.asarray(normals, dtype=float))
    return pcd


def crop_mask(points: np.ndarray, cfg: FitConfig) -> np.ndarray:
    """Points that may be the truck: above the ground, below max_height, within max_range."""
    z = points[:, 2]
    r = np.hypot(points[:, 0], points[:, 1])
    return (z > cfg.ground_height) & (z < cfg.max_height) & (r <= cfg.max_range)


def clusters(points: np.ndarray, eps: float, min_points: int,
             cell: float = 0.0) -> List[np.ndarray]:
    """DBSCAN (open3d) on the horizontal positions; index arrays, largest first.

    With cell > 0 [m] the points are first binned into square cells of that size, and the cells'
    centres are clustered (min_points then counts cells): far cheaper for dense clouds.
    """
    if len(points) < min_points:
        return []
    xy = points[:, :2]
    inverse = None
    if cell > 0.0:
        keys, inverse = np.unique(np.floor(xy / cell).astype(np.int64), axis=0,
                                  return_inverse=True)
        xy = (keys + 0.5) * cell
        inverse = inverse.reshape(-1)
    flat = np.column_stack([xy, np.zeros(len(xy))])
    labels = np.asarray(_cloud(flat).cluster_dbscan(eps=eps, min_points=min_points))
    if inverse is not None:
        labels = labels[inverse]
    out = [np.nonzero(labels == k)[0] for k in range(labels.max() + 1)] if labels.size else []
    return sorted(out, key=len, reverse=True)


def _extent(points: np.ndarray) -> float:
    xy = points[:, :2]
    return float(np.linalg.norm(xy.max(axis=0) - xy.min(axis=0))) if len(xy) else 0.0


class TruckFitter:
    """Fits the truck model to one sensor's points. Keeps no state between calls."""

    def __init__(self, model: TruckModel, config: FitConfig, source: str):
        self.model = model
        self.cfg = config
        self.source = source
        fp = model.footprint
        self.diagonal = float(math.hypot(fp[0, 1] - fp[0, 0], fp[1, 1] - fp[1, 0]))
        self._rng = np.random.default_rng(config.seed)
        self.coarse_runs = 0

    # --- segmentation -----------------------------------------------------------------------
    def round(self, xy: np.ndarray) -> bool:
        """True when a circle of at most round_radius fits the points (N, 2) within round_rmse:
        an upright cylinder's arc (a pole, a person), not a face of the truck."""
        if self.cfg.round_radius <= 0.0 or len(xy) < 5:
            return False
        fit = circle_fit(xy)
        return fit is not None and fit[1] <= self.cfg.round_radius and \
            fit[2] <= self.cfg.round_rmse

    def candidate_groups(self, points: np.ndarray,
                         without_round: bool = False) -> List[np.ndarray]:
        """Groups of clusters that could together be one truck, largest first; `without_round`:
        leave out the round clusters (see round())."""
        cfg = self.cfg
        found = [c for c in clusters(points, cfg.cluster_eps, cfg.cluster_min_points,
                                     cfg.cluster_cell)
                 if _extent(points[c]) <= self.diagonal + 0.5
                 and not (without_round and self.round(points[c, :2]))]
        groups: List[np.ndarray] = []
        used = [False] * len(found)
        for i, c in enumerate(found):
            if used[i]:
                continue
            group = c
            used[i] = True
            for j in range(i + 1, len(found)):
                if not used[j]:
                    both = np.concatenate([group, found[j]])
                    if _extent(points[both]) <= self.diagonal + 0.3:
                        group = both
                        used[j] = True
            groups.append(group)
        return sorted(groups, key=len, reverse=True)

    # --- hypotheses -------------------------------------------------------------------------
    def dominant_direction(self, points: np.ndarray) -> Optional[float]:
        """Direction [rad] of the dominant vertical face (open3d RANSAC plane), or None."""
        cfg = self.cfg
        pts = points
        if not cfg.point_to_plane:
            # Planar scans: lift each point to a random height, so that the only planes that
            # hold many points are vertical ones through the scan's straight runs.
            pts = points.copy()
            pts[:, 2] = self._rng.uniform(0.0, 1.0, len(points))
        else:
            pcd = _cloud(points)
            pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(20))
            vertical = np.abs(np.asarray(pcd.normals)[:, 2]) < 0.3
            pts = points[vertical]
        if len(pts) < 10:
            return None
        o3d.utility.random.seed(cfg.seed)
        plane, inliers = _cloud(pts).segment_plane(cfg.ransac_distance, 3,
                                                   cfg.ransac_iterations)
        a, b, c = plane[:3]
        if abs(c) > 0.3 or len(inliers) < 5:
            return None
        return math.atan2(a, -b)  # along the face: perpendicular to its normal (a, b)

    def footprint(self, eyes: Sequence[Tuple[np.ndarray, float]]) -> np.ndarray:
        """x and y ranges [m] of what the sensors can see of the truck (truck frame): for planar
        scans the outline at their heights (the chassis lies below them), else all of it."""
        if self.cfg.point_to_plane:
            return self.model.footprint
        rings = [self.model.ring(h, 0.05)[0] for _, h in eyes]
        pts = np.concatenate(rings) if rings else np.zeros((0, 3))
        if not len(pts):
            return self.model.footprint
        return np.array([[pts[:, 0].min(), pts[:, 0].max()], [pts[:, 1].min(), pts[:, 1].max()]])

    def global_hypotheses(self, points: np.ndarray, eye: np.ndarray,
                          footprint: Optional[np.ndarray] = None) -> List[np.ndarray]:
        """Initial truck poses (4x4) from the dominant face and the cluster's extent.

        For each of the four yaws, the cluster's extent in those axes (for 3D clouds between
        percentiles, against stray points) places the truck: across it, the side towards the
        sensor is the near face, or the middle (a 3D cloud may cover the whole top); along it,
        either end of the extent, or its middle.
        """
        theta = self.dominant_direction(points)
        if theta is None:
            return []
        fp = self.model.footprint if footprint is None else footprint
        out = []
        for k in range(4):
            yaw = wrap(theta + k * math.pi / 2.0)
            c, s = math.cos(yaw), math.sin(yaw)
            rot = np.array([[c, -s], [s, c]])
            u = points[:, :2] @ rot                 # points in the candidate truck axes
            e = eye[:2] @ rot
            q = self.cfg.extent_percentile
            lo, hi = np.percentile(u, q, axis=0), np.percentile(u, 100.0 - q, axis=0)
            near = (lo[1] - fp[1, 0]) if e[1] < 0.5 * (lo[1] + hi[1]) else (hi[1] - fp[1, 1])
            ys = [near]
            if self.cfg.point_to_plane:
                ys.append(0.5 * (lo[1] + hi[1]) - 0.5 * (fp[1, 0] + fp[1, 1]))
            xs = [lo[0] - fp[0, 0], hi[0] - fp[0, 1]]
            xs.append(0.5 * (xs[0] + xs[1]))
            for ty in sorted(set(round(v, 1) for v in ys)):
                for tx in sorted(set(round(v, 1) for v in xs)):
                    t = rot @ np.array([tx, ty])
                    out.append(pose_matrix(t[0], t[1], yaw))
        return out

    # --- refinement -------------------------------------------------------------------------
    def _target(self, T: np.ndarray, eyes: Sequence[Tuple[np.ndarray, float]],
                spacing: float) -> Tuple[np.ndarray, np.ndarray]:
        """Model samples (truck frame) visible from the sensors at truck pose T."""
        inv = np.linalg.inv(T)
        pts, nrm = [], []
        for eye, height in eyes:
            eye_t = inv[:3, :3] @ eye + inv[:3, 3]
            if self.cfg.point_to_plane:
                p, n = self.model.surface(spacing)
            else:
                p, n = self.model.ring(height - T[2, 3], spacing)
            if not len(p):
                continue
            vis = self.model.visible(p, n, eye_t)
            pts.append(p[vis])
            nrm.append(n[vis])
        if not pts:
            return np.zeros((0, 3)), np.zeros((0, 3))
        return np.concatenate(pts), np.concatenate(nrm)

    def _icp(self, src: o3d.geometry.PointCloud, T: np.ndarray,
             target: Tuple[np.ndarray, np.ndarray], d: float) -> Optional[np.ndarray]:
        cfg = self.cfg
        tp, tn = target
        if len(tp) < 10:
            return None
        if cfg.point_to_plane:
            est = reg.TransformationEstimationPointToPlane(reg.TukeyLoss(k=d))
        else:
            est = reg.TransformationEstimationPointToPoint()
        res = reg.registration_icp(src, _cloud(tp, tn), d, np.linalg.inv(T), est,
                                   reg.ICPConvergenceCriteria(max_iteration=cfg.icp_iterations))
        x, y, yaw, z = ground_pose(np.linalg.inv(res.transformation))
        Tn = pose_matrix(x, y, yaw, z if cfg.point_to_plane else 0.0)
        # A stage cannot move the truck farther than its correspondence distance allows; a
        # larger step is the solver running off along a direction the points do not pin down
        # (a partial view of a 3D cloud makes point-to-plane ICP singular): keep the pose.
        if not np.all(np.isfinite(Tn)) or np.linalg.norm(Tn[:3, 3] - T[:3, 3]) > 2.0 * d + 0.1 \
                or abs(wrap(yaw - ground_pose(T)[2])) > 0.6:
            return T
        return Tn

    def refine(self, points: np.ndarray, T0: np.ndarray,
               eyes: Sequence[Tuple[np.ndarray, float]], start: int = 0,
               stop: Optional[int] = None) -> Optional[np.ndarray]:
        """ICP from truck pose T0 (4x4 in base_link), stages start..stop-1; pose or None.

        After each stage the pose is projected onto the ground (x, y, yaw; and z for 3D
        clouds): the truck stands on flat ground.
        """
        cfg = self.cfg
        full = _cloud(points)
        T = T0.copy()
        n = len(cfg.icp_stages)
        cache: Optional[Tuple[np.ndarray, float, Tuple[np.ndarray, np.ndarray]]] = None
        for i in range(start, n if stop is None else stop):
            d, voxel, spacing = cfg.icp_stages[i]
            src = full.voxel_down_sample(voxel) if voxel > 0.0 else full
            repeats = cfg.final_repeats if i == n - 1 else 1
            for _ in range(max(1, repeats)):
                # What the sensors see of the model changes little over a few centimetres:
                # cast again only when the pose has moved (or the spacing changed).
                if cache is None or cache[1] != spacing or \
                        np.linalg.norm(cache[0][:3, 3] - T[:3, 3]) > 0.05 or \
                        abs(wrap(ground_pose(cache[0])[2] - ground_pose(T)[2])) > 0.02:
                    cache = (T.copy(), spacing, self._target(T, eyes, spacing))
                Tn = self._icp(src, T, cache[2], d)
                if Tn is None:
                    return None
                step = np.linalg.norm(Tn[:3, 3] - T[:3, 3])
                turn = abs(wrap(ground_pose(Tn)[2] - ground_pose(T)[2]))
                T = Tn
                if step < 1e-3 and turn < math.radians(0.01):
                    break
        return T

    # --- scoring ----------------------------------------------------------------------------
    def evaluate(self, points: np.ndarray, T: np.ndarray,
                 eyes: Sequence[Tuple[np.ndarray, float]],
                 beams: Optional[Sequence[FreeSpace]] = None, inlier: Optional[float] = None,
                 spacing: Optional[float] = None) -> dict:
        """Inliers, RMS, covariance, and free-space violations of truck pose T."""
        cfg = self.cfg
        tp, tn = self._target(T, eyes, cfg.icp_stages[-1][2] if spacing is None else spacing)
        out = {'T': T, 'inliers': 0, 'fitness': 0.0, 'rmse': math.inf,
               'cov': np.diag([math.inf] * 3), 'violations': 0, 'expected': 0}
        if len(tp) < 10:
            return out
        inv = np.linalg.inv(T)
        local = points @ inv[:3, :3].T + inv[:3, 3]
        res = reg.evaluate_registration(_cloud(local), _cloud(tp),
                                        inlier or cfg.inlier_distance, np.eye(4))
        pairs = np.asarray(res.correspondence_set, dtype=int).reshape(-1, 2)
        n_in = len(pairs)
        out['inliers'] = n_in
        out['fitness'] = n_in / max(1, len(points))
        if n_in:
            p, q, n = local[pairs[:, 0]], tp[pairs[:, 1]], tn[pairs[:, 1]]
            resid = np.einsum('ij,ij->i', p - q, n) if cfg.point_to_plane else \
                np.linalg.norm(p - q, axis=1)
            out['rmse'] = float(math.sqrt(np.mean(resid ** 2)))
            cells = len(np.unique(np.floor(q / cfg.corr_length).astype(np.int64), axis=0))
            out['cov'] = self._covariance(q, n, out['rmse'], n_in / max(1, cells),
                                          ground_pose(T)[2])
        if beams:
            v = e = 0
            for b in beams:
                if isinstance(b, DepthView):
                    dv, de = self._depth_violations(b, tp, tn, T)
                    v, e = v + dv, e + de
                    continue
                o_t = inv[:3, :3] @ b.origin + inv[:3, 3]
                d_t = b.dirs @ inv[:3, :3].T
                t_model = self.model.cast(o_t[None, :], d_t)
                hits = np.isfinite(t_model)
                e += int(hits.sum())
                v += int(np.sum(hits & (b.ranges > t_model + cfg.violation_margin)))
            out['violations'], out['expected'] = v, e
        return out

    def _depth_violations(self, view: DepthView, samples: np.ndarray, normals: np.ndarray,
                          T: np.ndarray) -> Tuple[int, int]:
        """(violations, expected) of the visible model samples (truck frame) in a depth view:
        a sample whose pixel saw something farther than it (by the margin) is seen through.
        Faces seen at more than 70 deg from their normal are left out: stereo hardly measures
        them, and the depth around them is of what lies behind."""
        cfg = self.cfg
        base = samples @ T[:3, :3].T + T[:3, 3]
        ray = base - view.pos
        cos = np.abs(np.einsum('ij,ij->i', normals @ T[:3, :3].T, ray)) / \
            np.maximum(np.linalg.norm(ray, axis=1), 1e-9)
        pts = ray @ view.rot
        z = pts[:, 2]
        front = (z > 0.1) & (cos > 0.34)
        h, w = view.depth.shape
        u = np.rint(view.fx * pts[front, 0] / z[front] + view.cx).astype(int)
        v = np.rint(view.fy * pts[front, 1] / z[front] + view.cy).astype(int)
        inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
        seen = view.depth[v[inside], u[inside]]
        zm = z[front][inside]
        valid = np.isfinite(seen)
        margin = cfg.violation_margin + cfg.violation_growth * zm[valid] ** 2
        return int(np.sum(seen[valid] > zm[valid] + margin)), int(valid.sum())

    def _covariance(self, q: np.ndarray, n: np.ndarray, rmse: float, inflation: float,
                    yaw: float) -> np.ndarray:
        """Covariance of (x, y, yaw) in base_link from point-to-plane residuals at model
        points q with normals n (truck frame); the yaw turns about the truck frame's origin."""
        cfg = self.cfg
        J = np.column_stack([n[:, 0], n[:, 1], n[:, 1] * q[:, 0] - n[:, 0] * q[:, 1]])
        H = J.T @ J
        sigma2 = max(rmse, cfg.sigma_floor) ** 2
        inflation = max(1.0, inflation)
        try:
            cov_t = np.linalg.inv(H + 1e-9 * np.eye(3)) * sigma2 * inflation
        except np.linalg.LinAlgError:
            return np.diag([math.inf] * 3)
        c, s = math.cos(yaw), math.sin(yaw)
        A = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return A @ cov_t @ A.T + np.diag(cfg.cov_floor)

    # --- the whole fit ----------------------------------------------------------------------
    def fit(self, points: np.ndarray, eyes: Sequence[Tuple[np.ndarray, float]],
            beams: Optional[Sequence[FreeSpace]] = None, prior: Optional[Estimate] = None,
            stamp: float = 0.0) -> Tuple[Optional[Estimate], str]:
        """Fit the truck to points (N, 3) in base_link seen from `eyes` [(position, height)].

        Returns (estimate, reason): the estimate is None when no truck is seen or the fit is
        poor, and the reason says which check failed.
        """
        cfg = self.cfg
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        pts = pts[crop_mask(pts, cfg)]
        if len(pts) < cfg.min_points:
            return None, f'{len(pts)} points above the ground in range; no truck seen'
        groups = self.candidate_groups(pts)
        if not groups:
            return None, "no cluster of points of a truck's size"
        best, tried, why = self._fit_groups(pts, groups, eyes, beams, prior)
        if best is None:
            # A pole or a person beside the truck joins its cluster and spoils the fit: again
            # without the round clusters.
            fewer = self.candidate_groups(pts, without_round=True)
            if fewer and sum(map(len, fewer)) < sum(map(len, groups)):
                best, more, why2 = self._fit_groups(pts, fewer, eyes, beams, prior)
                tried += more
                if best is None:
                    why = f'{why}; without the round clusters: {why2}'
        if best is None:
            return None, f'fit rejected after {tried} ICP runs: {why}'
        ev, n_pts, from_prior = best
        x, y, yaw, z = ground_pose(ev['T'])
        z_var = 0.02 ** 2 if cfg.point_to_plane else 0.05 ** 2
        est = Estimate(x, y, wrap(yaw), z, ev['cov'], z_var, stamp, self.source, ev['fitness'],
                       ev['rmse'], ev['inliers'], n_pts, ev['violations'], ev['expected'],
                       tried, from_prior)
        return est, 'ok'

    def _fit_groups(self, pts: np.ndarray, groups: List[np.ndarray],
                    eyes: Sequence[Tuple[np.ndarray, float]],
                    beams: Optional[Sequence[FreeSpace]],
                    prior: Optional[Estimate]) -> Tuple[Optional[tuple], int, str]:
        """The best fit of the two largest groups: ((evaluation, points, from the prior) or
        None, ICP runs, why the last one failed)."""
        cfg = self.cfg
        eye = np.mean([e for e, _ in eyes], axis=0)
        best, tried, why = None, 0, 'no hypothesis converged'
        for group in groups[:2]:
            gp = pts[group]
            if len(gp) < cfg.min_points:
                continue
            if _extent(gp) < cfg.min_extent:
                why = (f'the cluster spans {_extent(gp):.1f} m, less than {cfg.min_extent:.1f} m: '
                       'too little of the truck is seen')
                continue
            passed: List[Tuple[float, dict, bool]] = []
            if prior is not None:
                centre = np.array([prior.x, prior.y])
                if np.min(np.linalg.norm(gp[:, :2] - centre, axis=1)) <= \
                        0.5 * self.diagonal + cfg.prior_radius:
                    start = max(0, len(cfg.icp_stages) - 2)
                    T = self.refine(gp, pose_matrix(prior.x, prior.y, prior.yaw, prior.z),
                                    eyes, start)
                    tried += 1
                    if T is not None:
                        ev = self.evaluate(gp, T, eyes, beams)
                        ok, reason = self._check(ev, len(gp))
                        x, y, yaw, _ = ground_pose(T)
                        moved = math.hypot(x - prior.x, y - prior.y)
                        if ok and (moved > cfg.prior_gate[0]
                                   or abs(wrap(yaw - prior.yaw)) > cfg.prior_gate[1]):
                            ok, reason = False, (f'the fit left its prior by {moved:.2f} m')
                        if ok:
                            passed.append((self._score(ev), ev, True))
                        else:
                            why = reason
            if not passed:
                ranked = self._ranked(gp, eye, eyes, beams)
                tried += self.coarse_runs
                for T0, start in ranked:
                    T = self.refine(gp, T0, eyes, start)
                    if T is None:
                        continue
                    ev = self.evaluate(gp, T, eyes, beams)
                    ok, reason = self._check(ev, len(gp))
                    if ok:
                        passed.append((self._score(ev), ev, False))
                    elif not passed:
                        why = reason
            if passed:
                passed.sort(key=lambda t: -t[0])
                rival = self._rival(passed, len(gp))
                if rival is not None:
                    why = rival
                    continue
                best = (passed[0][1], len(gp), passed[0][2])
                break
        return best, tried, why

    def _ranked(self, points: np.ndarray, eye: np.ndarray,
                eyes: Sequence[Tuple[np.ndarray, float]],
                beams: Optional[Sequence[FreeSpace]]) -> List[Tuple[np.ndarray, int]]:
        """The global hypotheses after the coarse ICP stage, best first, with the stage to go on
        from: each is refined coarsely and scored there; the best `refine_best` go on."""
        cfg = self.cfg
        scored = []
        d0, _, s0 = cfg.icp_stages[0]
        self.coarse_runs = 0
        for T0 in self.global_hypotheses(points, eye, self.footprint(eyes)):
            self.coarse_runs += 1
            T = self.refine(points, T0, eyes, 0, 1)
            if T is None:
                continue
            ev = self.evaluate(points, T, eyes, beams, min(d0, cfg.prescore_distance), s0)
            scored.append((ev['inliers'] - 3.0 * ev['violations'], len(scored), T))
        scored.sort(key=lambda t: (-t[0], t[1]))
        return [(T, 1) for _, _, T in scored[:cfg.refine_best]]

    @staticmethod
    def _score(ev: dict) -> float:
        return ev['inliers'] - 3.0 * ev['violations']

    def _rival(self, passed: List[Tuple[float, dict, bool]], n_points: int) -> Optional[str]:
        """Why the best fit is ambiguous, or None: another pose, distinct from it (0.3 m or
        5 deg apart), explains the points about as well (at most max(3, 1 %) more outliers
        or violations)."""
        _, best, _ = passed[0]
        bx, by, byaw, _ = ground_pose(best['T'])
        bad = n_points - best['inliers'] + best['violations']
        for _, ev, _ in passed[1:]:
            x, y, yaw, _ = ground_pose(ev['T'])
            if math.hypot(x - bx, y - by) < 0.3 and abs(wrap(yaw - byaw)) < math.radians(5.0):
                continue
            if n_points - ev['inliers'] + ev['violations'] <= bad + max(3, 0.01 * n_points):
                return (f'ambiguous: poses ({bx:.2f}, {by:.2f}, {math.degrees(byaw):.0f} deg) '
                        f'and ({x:.2f}, {y:.2f}, {math.degrees(yaw):.0f} deg) fit the points '
                        'about as well; too little of the truck is seen')
        return None

    def _check(self, ev: dict, n_points: int) -> Tuple[bool, str]:
        cfg = self.cfg
        if ev['inliers'] < cfg.min_points:
            return False, f'{ev["inliers"]} inliers < {cfg.min_points}'
        if ev['fitness'] < cfg.min_fitness:
            return False, (f'only {100 * ev["fitness"]:.0f} % of the {n_points} points fit the '
                           f'model (need {100 * cfg.min_fitness:.0f} %)')
        if ev['rmse'] > cfg.max_rmse:
            return False, f'RMS {ev["rmse"]:.3f} m > {cfg.max_rmse:.3f} m'
        if ev['expected'] and ev['violations'] > max(3, cfg.max_violations * ev['expected']):
            return False, (f'{ev["violations"]} of {ev["expected"]} rays pass through where '
                           'the truck would stand')
        z = ev['T'][2, 3]
        if abs(z) > cfg.max_z_offset:
            return False, (f'the fitted truck would stand {z:+.2f} m off the ground (more than '
                           f'{cfg.max_z_offset:.2f} m)')
        std = np.sqrt(np.maximum(np.diag(ev['cov']), 0.0))
        if not np.all(np.isfinite(std)) or max(std[0], std[1]) > cfg.max_position_std:
            return False, f'position too uncertain (std {std[0]:.2f}, {std[1]:.2f} m)'
        if std[2] > cfg.max_yaw_std:
            return False, f'yaw too uncertain (std {math.degrees(std[2]):.1f} deg)'
        return True, 'ok'


def fuse(a: Optional[Estimate], b: Optional[Estimate],
         gate: float = 16.3) -> Tuple[Optional[Estimate], str]:
    """Information-weighted mean of two estimates of x, y, yaw; z from the one that measures it.

    Estimates whose Mahalanobis distance exceeds `gate` (chi-square, 3 dof, 0.999) disagree;
    then the one with the smaller covariance is kept and the reason says so.
    """
    if a is None or b is None:
        return (a or b), 'one sensor'
    va = np.array([a.x, a.y, a.yaw])
    vb = np.array([b.x, b.y, a.yaw + wrap(b.yaw - a.yaw)])
    d = vb - va
    S = a.cov + b.cov
    try:
        m2 = float(d @ np.linalg.solve(S, d))
        Ia, Ib = np.linalg.inv(a.cov), np.linalg.inv(b.cov)
    except np.linalg.LinAlgError:
        return (a if np.linalg.det(a.cov) <= np.linalg.det(b.cov) else b), 'singular covariance'
    if m2 > gate:
        keep = a if np.linalg.det(a.cov) <= np.linalg.det(b.cov) else b
        return keep, (f'{a.source} and {b.source} disagree (Mahalanobis^2 {m2:.1f}); kept '
                      f'{keep.source}')
    cov = np.linalg.inv(Ia + Ib)
    v = cov @ (Ia @ va + Ib @ vb)
    za, zb = (a.z, a.z_var), (b.z, b.z_var)
    wz = zb[1] / (za[1] + zb[1])
    z = wz * za[0] + (1.0 - wz) * zb[0]
    z_var = za[1] * zb[1] / (za[1] + zb[1])
    fused = Estimate(float(v[0]), float(v[1]), wrap(float(v[2])), z, cov, z_var,
                     max(a.stamp, b.stamp), 'fused', min(a.fitness, b.fitness),
                     max(a.rmse, b.rmse), a.inliers + b.inliers, a.points + b.points,
                     a.violations + b.violations, a.expected + b.expected,
                     a.hypotheses + b.hypotheses, a.used_prior and b.used_prior)
    return fused, 'fused'
