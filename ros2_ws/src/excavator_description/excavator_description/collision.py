"""Clearance between the machine's whole geometry and what stands around it (no rclpy).

The machine: every geom of the MJCF (the undercarriage, the turret's house, counterweight and
cab, the boom, the stick and the bucket's plates) covered by spheres in its body's frame, so
that the union of the spheres holds the geom (a conservative cover: a capsule by spheres along
its axis, a box by one sphere per cell of a grid; each sphere reaches `inflation` [m] or less
past the geom). Obstacles: oriented boxes (the truck's bed, walls, chassis, cab and wheels, from
the scene model, placed at a truck pose) and upright cylinders standing on the ground (poles,
people). Distances are signed (< 0: overlap), in m.

A path is checked at its samples and between them: the least clearance between two samples is
taken as the lesser of theirs minus half the most any sphere moved from one to the other (a
point of a rigid body on a joint-space segment stays within half its chord, plus the chord's
sagitta, of one of the two ends; the sagitta of a sample spacing under 0.1 rad is under 1.3 %
of the chord and is added).

Body poses come from the MJCF's bodies and hinges, vectorised over the samples (the same chain
as mujoco.mj_kinematics; a test compares them).
"""
from dataclasses import dataclass
import math
from pathlib import Path
from typing import List, Optional, Sequence, Tuple, Union

import mujoco
import numpy as np

from . import paths
from .kinematics import JOINT_NAMES

SAGITTA = 1.013                      # chord -> arc bound for steps under 0.1 rad (see module)


@dataclass(frozen=True)
class Box:
    """An oriented box: centre [m], rotation (columns: its axes), half sizes [m]."""

    name: str
    center: np.ndarray
    rot: np.ndarray
    half: np.ndarray


@dataclass(frozen=True)
class Cylinder:
    """An upright cylinder on the ground: axis at (x, y) [m], radius [m], top at height [m]."""

    name: str
    x: float
    y: float
    radius: float
    height: float


Obstacle = Union[Box, Cylinder]


@dataclass
class Clearance:
    """The least clearance along a path and where it is."""

    distance: float                  # [m] least signed distance (< 0: overlap); inf: none near
    index: int                       # the sample (or the segment's first sample) of it; -1: none
    body: str                        # the machine's body ('bucket', 'stick', ...)
    obstacle: str                    # the obstacle's name
    per_sample: np.ndarray           # [m] least distance at each sample (inf where none near)
    geom: str = ''                   # the machine's geom ('bucket_shell', ...)

    def ok(self, margin: float) -> bool:
        return self.distance >= margin


def _quat_mat(quat: np.ndarray) -> np.ndarray:
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, np.asarray(quat, dtype=float))
    return out.reshape(3, 3)


def _cells(lo: float, hi: float, spacing: float) -> Tuple[np.ndarray, float]:
    """Centres of the fewest equal cells of [lo, hi] no longer than spacing, and their half."""
    n = max(1, int(math.ceil((hi - lo) / spacing - 1e-9)))
    half = 0.5 * (hi - lo) / n
    return lo + half * (2 * np.arange(n) + 1), half


def _cover_box(half: np.ndarray, spacing: float) -> Tuple[np.ndarray, np.ndarray]:
    """Sphere centres (M, 3) and radii (M,) that cover a box of half sizes half.

    A plate (its thinnest half size at most spacing / 2) gets one layer of cells through its
    thickness. A thicker box gets its surface covered, face by face: anything that reaches into
    a box from outside crosses its surface, so the sign of a clearance is kept, and the
    distance to the cover is never more than the distance to the box.
    """
    t = int(np.argmin(half))
    if half[t] <= 0.5 * spacing:
        axes = [_cells(-h, h, spacing) for h in half]
        axes[t] = (np.zeros(1), half[t])
        grid = np.stack(np.meshgrid(*[a[0] for a in axes], indexing='ij'),
                        axis=-1).reshape(-1, 3)
        return grid, np.full(len(grid), math.sqrt(sum(a[1] ** 2 for a in axes)))
    centres, radii = [], []
    for axis in range(3):
        others = [i for i in range(3) if i != axis]
        (u, hu), (v, hv) = (_cells(-half[i], half[i], spacing) for i in others)
        uu, vv = np.meshgrid(u, v, indexing='ij')
        for sign in (-1.0, 1.0):
            face = np.zeros((uu.size, 3))
            face[:, axis] = sign * half[axis]
            face[:, others[0]], face[:, others[1]] = uu.ravel(), vv.ravel()
            centres.append(face)
            radii.append(np.full(uu.size, math.hypot(hu, hv)))
    return np.concatenate(centres), np.concatenate(radii)


def _cover_capsule(radius: float, half_length: float, spacing: float) -> Tuple[np.ndarray, float]:
    n = max(1, int(math.ceil(2.0 * half_length / spacing - 1e-9)))
    z = np.linspace(-half_length, half_length, n + 1)
    step = 2.0 * half_length / n
    return np.column_stack([np.zeros_like(z), np.zeros_like(z), z]), \
        math.hypot(radius, 0.5 * step)


def geom_spheres(kind: int, size: np.ndarray, spacing: float) -> Tuple[np.ndarray, np.ndarray]:
    """Sphere centres (M, 3) in the geom's frame and radii (M,) that cover one geom."""
    size = np.asarray(size, dtype=float)
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        return _cover_box(size[:3], spacing)
    if kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return _cover_box(np.array([size[0], size[0], size[1]]), spacing)
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        c, r = _cover_capsule(size[0], size[1], spacing)
    elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        c, r = np.zeros((1, 3)), float(size[0])
    else:
        raise ValueError(f'geom type {kind} is not supported by the collision cover')
    return c, np.full(len(c), r)


class MachineCollision:
    """The machine's spheres, placed for joint positions, and their clearance to obstacles.

    mjcf: the machine's MJCF (default: excavator.xml). spacing [m]: the cover's cell size (a
    sphere reaches at most about 0.75 spacing past a plate or a capsule it covers; twice that
    past a thick box, covered coarser). chunk [m]: the broad phase's cell.
    """

    def __init__(self, mjcf: Optional[Union[str, Path]] = None, spacing: float = 0.1,
                 chunk: float = 0.6):
        if not (math.isfinite(spacing) and spacing > 0.0):
            raise ValueError(f'spacing must be > 0 [m], got {spacing}')
        self.path = Path(mjcf) if mjcf else paths.model_path()
        m = mujoco.MjModel.from_xml_path(str(self.path))
        self.model = m
        self.qadr = np.array([m.joint(j).qposadr[0] for j in JOINT_NAMES])
        # Bodies of the machine: the chain from base_link; static ones are placed once.
        base = m.body('base_link').id
        bodies = [b for b in range(m.nbody) if self._under(m, b, base)]
        self.bodies = bodies
        self.body_names = [m.body(b).name for b in bodies]
        self._index = {b: i for i, b in enumerate(bodies)}
        centres, radii, owner, chunks, names = [], [], [], [], []
        count = 0
        for g in range(m.ngeom):
            b = int(m.geom_bodyid[g])
            if b not in self._index or m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0:
                continue
            kind, size = int(m.geom_type[g]), m.geom_size[g]
            # A thick box (the house, the tracks) is covered coarser: its spheres reach further
            # past it, and it never comes near the truck in a load.
            thick = kind == mujoco.mjtGeom.mjGEOM_BOX and np.min(size[:3]) > 0.5 * spacing
            c, r = geom_spheres(kind, size, 2.0 * spacing if thick else spacing)
            size_chunk = 2.5 * chunk if thick else chunk
            c = c @ _quat_mat(m.geom_quat[g]).T + m.geom_pos[g]
            centres.append(c)
            radii.append(r)
            owner.append(np.full(len(r), self._index[b]))
            # The broad phase: the geom's spheres in chunks of about chunk [m], each bounded
            # by a sphere.
            cell = np.floor((c - c.min(axis=0)) / size_chunk).astype(int)
            _, label = np.unique(cell, axis=0, return_inverse=True)
            for lab in range(label.max() + 1):
                sel = np.flatnonzero(label.ravel() == lab)
                mid = 0.5 * (c[sel].min(axis=0) + c[sel].max(axis=0))
                reach = float(np.max(np.linalg.norm(c[sel] - mid, axis=1) + r[sel]))
                chunks.append((self._index[b], count + sel, mid, reach, len(names)))
            names.append(m.geom(g).name)
            count += len(r)
        if not centres:
            raise ValueError(f'the model {self.path} has no collision geoms on the machine')
        self.centres = np.concatenate(centres)          # in the owner body's frame
        self.radii = np.concatenate(radii)
        self.owner = np.concatenate(owner)
        self.geom_names = names
        self._chunks = chunks
        self._chunk_body = np.array([ch[0] for ch in chunks])
        self._chunk_mid = np.array([ch[2] for ch in chunks])
        self._chunk_reach = np.array([ch[3] for ch in chunks])
        self._body_chunks = [np.flatnonzero(self._chunk_body == i) for i in range(len(bodies))]
        # Per body, each chunk's spheres padded to its longest chunk by repeating the first
        # (harmless to a least distance).
        self._chunk_tables = []
        for gs in self._body_chunks:
            longest = max([len(chunks[g][1]) for g in gs], default=0)
            self._chunk_tables.append(np.array(
                [np.r_[chunks[g][1], np.full(longest - len(chunks[g][1]), chunks[g][1][0])]
                 for g in gs], dtype=int).reshape(len(gs), longest))
        self._body_mid = np.zeros((len(bodies), 3))
        self._body_reach = np.zeros(len(bodies))
        for i, gs in enumerate(self._body_chunks):
            if len(gs):
                lo = np.min(self._chunk_mid[gs] - self._chunk_reach[gs, None], axis=0)
                hi = np.max(self._chunk_mid[gs] + self._chunk_reach[gs, None], axis=0)
                self._body_mid[i] = 0.5 * (lo + hi)
                self._body_reach[i] = float(np.max(
                    np.linalg.norm(self._chunk_mid[gs] - self._body_mid[i], axis=1)
                    + self._chunk_reach[gs]))
        self.spacing = float(spacing)

    @staticmethod
    def _under(m, b: int, base: int) -> bool:
        while b > 0:
            if b == base:
                return True
            b = int(m.body_parentid[b])
        return False

    # --- kinematics ---------------------------------------------------------------------------
    def body_poses(self, Q: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Positions (N, B, 3) and rotations (N, B, 3, 3) of the machine's bodies in the
        world (= base_link) for joint positions Q (N, 4) [rad] in JOINT_NAMES order."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        if Q.ndim != 2 or Q.shape[1] != 4 or not np.all(np.isfinite(Q)):
            raise ValueError(f'Q must be finite joint positions of shape (N, 4) [rad], got '
                             f'shape {Q.shape}')
        m = self.model
        n = len(Q)
        qpos = np.zeros((n, m.nq))
        qpos[:, self.qadr] = Q
        pos = np.zeros((n, len(self.bodies), 3))
        rot = np.zeros((n, len(self.bodies), 3, 3))
        for i, b in enumerate(self.bodies):
            parent = int(m.body_parentid[b])
            if parent in self._index:
                pp, pr = pos[:, self._index[parent]], rot[:, self._index[parent]]
            else:
                pp, pr = np.zeros((n, 3)), np.broadcast_to(np.eye(3), (n, 3, 3))
            r_local = _quat_mat(m.body_quat[b])
            p = pp + np.einsum('nij,j->ni', pr, m.body_pos[b])
            r = pr @ r_local
            for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b]):
                if m.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
                    raise ValueError(f'joint {m.joint(j).name} is not a hinge')
                angle = qpos[:, m.jnt_qposadr[j]]
                axis = m.jnt_axis[j]
                anchor = m.jnt_pos[j]
                rj = _axis_angle(axis, angle)
                # Rotation about the axis through the anchor (in the body frame).
                p = p + np.einsum('nij,nj->ni', r, anchor - np.einsum('nij,j->ni', rj, anchor))
                r = r @ rj
            pos[:, i], rot[:, i] = p, r
        return pos, rot

    def spheres(self, Q: np.ndarray) -> np.ndarray:
        """Sphere centres (N, M, 3) in base_link for joint positions Q (N, 4) [rad]."""
        pos, rot = self.body_poses(Q)
        return pos[:, self.owner] + np.einsum('nmij,mj->nmi', rot[:, self.owner], self.centres)

    # --- clearance ----------------------------------------------------------------------------
    def clearance(self, Q: np.ndarray, obstacles: Sequence[Obstacle],
                  near: float = 0.5, between: bool = True) -> Clearance:
        """The least signed distance [m] between the machine at the joint positions Q (N, 4)
        [rad] and the obstacles. Distances beyond `near` [m] are not resolved (reported as
        inf). between: also bound the segments between consecutive samples (see the module)."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        n = len(Q)
        if not obstacles or n == 0:
            return Clearance(math.inf, -1, '', '', np.full(n, np.inf))
        nb = len(self.bodies)
        per = np.full((n, nb), np.inf)   # each body's least distance at each sample
        who = np.full((n, nb), -1)       # its chunk
        what = np.full((n, nb), -1)      # the obstacle
        pos, rot = self.body_poses(Q)
        # Broad phase 1: each body's bounding sphere, padded by the most any of its points
        # moves to a neighbouring sample (its centre's move plus the rotation at its reach).
        bc = pos + np.einsum('nbij,bj->nbi', rot, self._body_mid)             # (N, B, 3)
        pad = np.zeros((n, nb))
        step = np.zeros((max(n - 1, 0), nb))
        if between and n > 1:
            ang = _rotation_angle(rot[:-1].reshape(-1, 3, 3), rot[1:].reshape(-1, 3, 3))
            step = np.linalg.norm(np.diff(bc, axis=0), axis=2) \
                + 2.0 * self._body_reach * np.sin(0.5 * ang.reshape(n - 1, nb))
            pad[:-1] = 0.5 * SAGITTA * step
            pad[1:] = np.maximum(pad[1:], 0.5 * SAGITTA * step)
        far = _distance(bc, obstacles) - self._body_reach[None, :, None] - pad[..., None]
        for b in range(nb):
            hs = np.flatnonzero(np.min(far[:, b], axis=1) < near)
            ks = np.flatnonzero(np.min(far[hs, b], axis=0) < near) if len(hs) else hs
            if len(hs) == 0 or len(ks) == 0:
                continue
            # Broad phase 2: the body's chunks on those samples, against those obstacles.
            gs = self._body_chunks[b]
            cc = pos[hs, b][:, None, :] + self._chunk_mid[gs] @ rot[hs, b].transpose(0, 2, 1)
            cd = _distance(cc, [obstacles[k] for k in ks]) \
                - self._chunk_reach[gs][None, :, None] - pad[hs, b][:, None, None]
            hot_h, hot_g, hot_k = np.nonzero(cd < near)
            if len(hot_h) == 0:
                continue
            # Narrow phase: every sphere of each hot (sample, chunk, obstacle), at once.
            table = self._chunk_tables[b][hot_g]                               # (T, L)
            n_t = hs[hot_h]
            c = pos[n_t, b][:, None, :] + self.centres[table] @ rot[n_t, b].transpose(0, 2, 1)
            d = _paired(c, obstacles, ks[hot_k]) - self.radii[table]           # (T, L)
            best = np.min(d, axis=1)
            order = np.lexsort((best, n_t))          # per sample, its least first
            first = np.r_[True, n_t[order][1:] != n_t[order][:-1]]
            pick = order[first]
            rows = n_t[pick]
            better = best[pick] < per[rows, b]
            per[rows[better], b] = best[pick][better]
            who[rows[better], b] = gs[hot_g[pick]][better]
            what[rows[better], b] = ks[hot_k[pick]][better]
        # Between samples j and j + 1 a body keeps at least the lesser of its two clearances
        # less half the most any of its points moved (times the arc's excess over the chord).
        lower = per.copy()
        if between and n > 1:
            seg = np.minimum(per[:-1], per[1:]) - 0.5 * SAGITTA * step
            lower[:-1] = np.minimum(lower[:-1], seg)
        j, b = np.unravel_index(int(np.argmin(lower)), lower.shape)
        least = np.min(lower, axis=1)
        if not math.isfinite(lower[j, b]):
            return Clearance(math.inf, -1, '', '', least)
        src = j + 1 if j + 1 < n and per[j + 1, b] < per[j, b] else j
        gi, k = who[src, b], what[src, b]
        return Clearance(float(lower[j, b]), int(j), self.body_names[b], obstacles[k].name,
                         least, self.geom_names[self._chunks[gi][4]])


def _axis_angle(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotations (N, 3, 3) about a unit axis by angles (N,) [rad] (Rodrigues)."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def _rotation_angle(r0: np.ndarray, r1: np.ndarray) -> np.ndarray:
    """Angle [rad] of the rotation between (N, 3, 3) rotations."""
    tr = np.einsum('nij,nij->n', r0, r1)
    return np.arccos(np.clip(0.5 * (tr - 1.0), -1.0, 1.0))


def _distance(points: np.ndarray, obstacles: Sequence[Obstacle]) -> np.ndarray:
    """Signed distances (N, M, K) [m] from points (N, M, 3) to K obstacles (< 0 inside)."""
    out = np.empty(points.shape[:2] + (len(obstacles),))
    boxes = [k for k, ob in enumerate(obstacles) if isinstance(ob, Box)]
    if boxes:
        centre = np.array([obstacles[k].center for k in boxes])            # (K, 3)
        rot = np.array([obstacles[k].rot for k in boxes])                  # (K, 3, 3)
        half = np.array([obstacles[k].half for k in boxes])                # (K, 3)
        # In each box's frame: p_local = R^T (p - c) = R^T p - R^T c.
        flat = points.reshape(-1, 3) @ rot.transpose(1, 0, 2).reshape(3, -1)   # (NM, K*3)
        local = flat.reshape(points.shape[:2] + (len(boxes), 3)) \
            - np.einsum('ki,kij->kj', centre, rot)
        local = np.abs(local) - half
        out[..., boxes] = _signed(local)
    cyls = [k for k, ob in enumerate(obstacles) if not isinstance(ob, Box)]
    if cyls:
        xy = np.array([[obstacles[k].x, obstacles[k].y] for k in cyls])    # (K, 2)
        radius = np.array([obstacles[k].radius for k in cyls])
        height = np.array([obstacles[k].height for k in cyls])
        dr = np.linalg.norm(points[..., None, :2] - xy, axis=-1) - radius
        dz = np.maximum(points[..., None, 2] - height, -points[..., None, 2])
        out[..., cyls] = _signed(np.stack([dr, dz], axis=-1))
    return out


def _paired(points: np.ndarray, obstacles: Sequence[Obstacle], which: np.ndarray) -> np.ndarray:
    """Signed distances (T, L) [m] from points (T, L, 3) to the obstacle which[t] each."""
    out = np.empty(points.shape[:2])
    box = np.array([isinstance(obstacles[k], Box) for k in which], dtype=bool)
    if box.any():
        ks = which[box]
        centre = np.array([ob.center if isinstance(ob, Box) else np.zeros(3)
                           for ob in obstacles])[ks]
        rot = np.array([ob.rot if isinstance(ob, Box) else np.eye(3) for ob in obstacles])[ks]
        half = np.array([ob.half if isinstance(ob, Box) else np.zeros(3)
                         for ob in obstacles])[ks]
        local = np.abs((points[box] - centre[:, None, :]) @ rot)
        out[box] = _signed(local - half[:, None, :])
    if (~box).any():
        ks = which[~box]
        par = np.array([[ob.x, ob.y, ob.radius, ob.height] if isinstance(ob, Cylinder)
                        else [0.0] * 4 for ob in obstacles])[ks]
        pts = points[~box]
        dr = np.hypot(pts[..., 0] - par[:, None, 0], pts[..., 1] - par[:, None, 1]) \
            - par[:, None, 2]
        dz = np.maximum(pts[..., 2] - par[:, None, 3], -pts[..., 2])
        out[~box] = _signed(np.stack([dr, dz], axis=-1))
    return out


def _signed(local: np.ndarray) -> np.ndarray:
    """Signed distance from the per-axis excesses (..., D) of a point over a convex shape."""
    outside = np.sqrt(np.sum(np.square(np.maximum(local, 0.0)), axis=-1))
    return outside + np.minimum(np.max(local, axis=-1), 0.0)


class TruckGeometry:
    """The truck's geoms from the scene model, as boxes, placed at a pose in base_link."""

    def __init__(self, scene: Optional[Union[str, Path]] = None, body: str = 'truck'):
        path = Path(scene) if scene else paths.scene_path()
        m = mujoco.MjModel.from_xml_path(str(path))
        bid = m.body(body).id
        self.parts: List[Tuple[str, np.ndarray, np.ndarray, np.ndarray]] = []
        for g in range(m.ngeom):
            if m.geom_bodyid[g] != bid:
                continue
            kind, size = int(m.geom_type[g]), m.geom_size[g]
            if kind == mujoco.mjtGeom.mjGEOM_BOX:
                half = size[:3].copy()
            elif kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
                half = np.array([size[0], size[0], size[1]])   # its bounding box
            else:
                raise ValueError(f'truck geom {m.geom(g).name}: type {kind} is not supported')
            self.parts.append((m.geom(g).name, m.geom_pos[g].copy(), _quat_mat(m.geom_quat[g]),
                               half))
        if not self.parts:
            raise ValueError(f'the scene {path} has no geoms on body {body!r}')
        walls = [p for p in self.parts if 'wall' in p[0] or 'tailgate' in p[0]]
        self.wall_top = float(max(p[1][2] + p[3][2] for p in walls)) if walls else math.nan

    def bed_inside(self) -> Tuple[Tuple[float, float], Tuple[float, float]]:
        """((x0, x1), (y0, y1)) [m] in the truck frame: the bed's walls' inner faces (the
        tailgate and the front wall along x, the side walls along y)."""
        part = {name: (pos, half) for name, pos, _, half in self.parts}
        try:
            (tail, th), (front, fh) = part['bed_tailgate'], part['bed_wall_front']
            (right, rh), (left, lh) = part['bed_wall_right'], part['bed_wall_left']
        except KeyError as exc:
            raise ValueError(f'the truck model has no bed wall {exc}') from None
        return ((float(tail[0] + th[0]), float(front[0] - fh[0])),
                (float(right[1] + rh[1]), float(left[1] - lh[1])))

    def boxes(self, x: float, y: float, yaw: float, wall_top: Optional[float] = None,
              inflate: float = 0.0) -> List[Box]:
        """The truck at (x, y) [m], yaw [rad] in base_link, raised so that its walls' top is at
        wall_top [m] (default: the model's), each box grown by inflate [m]."""
        dz = 0.0 if wall_top is None or not math.isfinite(self.wall_top) \
            else float(wall_top) - self.wall_top
        c, s = math.cos(yaw), math.sin(yaw)
        rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        out = []
        for name, pos, rot, half in self.parts:
            centre = rz @ pos + np.array([x, y, dz])
            out.append(Box('truck ' + name.replace('truck_', ''), centre, rz @ rot,
                           half + inflate))
        return out
