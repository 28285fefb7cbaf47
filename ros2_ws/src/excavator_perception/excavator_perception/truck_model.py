"""The dump truck's shape for the fit (no rclpy): read from the scene model, never retyped.

The truck is body `truck` of excavator_description/mjcf/scene.xml: boxes (bed floor, four walls,
chassis, cab) and cylinders (wheels), in the truck frame (origin on the ground under the bed's
centre, x towards the cab). From those geoms this module builds

* a triangle mesh, for ray casting (what a sensor at a given pose can see; where a laser beam
  would have hit the truck);
* surface samples with outward normals on a regular grid (the model cloud for stereo);
* the cross-section outline at a given height (the model cloud for a planar laser, whose scan
  plane is parallel to the ground and so cuts the truck at a known height);
* the bed: the inside of the walls and the height of the walls' top.
"""
from dataclasses import dataclass
import math
from pathlib import Path
from typing import Dict, List, Optional, Tuple, Union

from excavator_description.paths import scene_path
import mujoco
import numpy as np
import open3d as o3d

from .machine import _inside

BOX = int(mujoco.mjtGeom.mjGEOM_BOX)
CYLINDER = int(mujoco.mjtGeom.mjGEOM_CYLINDER)
FLOOR_GEOM = 'bed_floor'
WALL_GEOMS = ('bed_wall_left', 'bed_wall_right', 'bed_wall_front', 'bed_tailgate')


@dataclass
class Geom:
    name: str
    kind: int
    size: np.ndarray      # MuJoCo size [m]: box half sizes; cylinder (radius, half height)
    pos: np.ndarray       # (3,) in the truck frame [m]
    rot: np.ndarray       # (3, 3) columns: the geom axes in the truck frame


def _grid(lo: float, hi: float, spacing: float) -> np.ndarray:
    n = max(1, int(math.ceil((hi - lo) / spacing - 1e-9)))
    return lo + (np.arange(n) + 0.5) * (hi - lo) / n


def _box_faces(half: np.ndarray, spacing: float) -> Tuple[np.ndarray, np.ndarray]:
    """Grid samples (N, 3) and outward normals on the six faces of a box (local frame)."""
    pts, nrm = [], []
    for axis in range(3):
        u, v = [i for i in range(3) if i != axis]
        gu, gv = np.meshgrid(_grid(-half[u], half[u], spacing),
                             _grid(-half[v], half[v], spacing), indexing='ij')
        for sign in (-1.0, 1.0):
            p = np.zeros((gu.size, 3))
            p[:, u], p[:, v], p[:, axis] = gu.ravel(), gv.ravel(), sign * half[axis]
            n = np.zeros_like(p)
            n[:, axis] = sign
            pts.append(p)
            nrm.append(n)
    return np.concatenate(pts), np.concatenate(nrm)


def _cylinder_surface(radius: float, half: float,
                      spacing: float) -> Tuple[np.ndarray, np.ndarray]:
    """Grid samples and outward normals on a cylinder about local z (side and both caps)."""
    n_around = max(8, int(math.ceil(2.0 * math.pi * radius / spacing)))
    a = (np.arange(n_around) + 0.5) * 2.0 * math.pi / n_around
    z = _grid(-half, half, spacing)
    ga, gz = np.meshgrid(a, z, indexing='ij')
    side = np.stack([radius * np.cos(ga.ravel()), radius * np.sin(ga.ravel()), gz.ravel()], 1)
    side_n = np.stack([np.cos(ga.ravel()), np.sin(ga.ravel()), np.zeros(ga.size)], 1)
    caps, caps_n = [], []
    for r in _grid(0.0, radius, spacing):
        k = max(4, int(math.ceil(2.0 * math.pi * r / spacing)))
        b = (np.arange(k) + 0.5) * 2.0 * math.pi / k
        for sign in (-1.0, 1.0):
            caps.append(np.stack([r * np.cos(b), r * np.sin(b), np.full(k, sign * half)], 1))
            caps_n.append(np.tile([0.0, 0.0, sign], (k, 1)))
    return (np.concatenate([side] + caps), np.concatenate([side_n] + caps_n))


class TruckModel:
    """The truck's geometry in the truck frame, from body `truck` of the scene MJCF."""

    def __init__(self, mjcf: Optional[Union[str, Path]] = None, body: str = 'truck'):
        self.path = Path(mjcf) if mjcf else scene_path()
        model = mujoco.MjModel.from_xml_path(str(self.path))
        try:
            bid = model.body(body).id
        except KeyError:
            raise KeyError(f'{self.path.name} has no body {body!r}') from None
        self.geoms: List[Geom] = []
        for g in range(model.ngeom):
            if model.geom_bodyid[g] != bid:
                continue
            rot = np.zeros(9)
            mujoco.mju_quat2Mat(rot, model.geom_quat[g])
            kind = int(model.geom_type[g])
            if kind not in (BOX, CYLINDER):
                raise ValueError(f'truck geom {model.geom(g).name!r} has type {kind}; the truck '
                                 'model supports boxes and cylinders')
            self.geoms.append(Geom(model.geom(g).name, kind, model.geom_size[g].copy(),
                                   model.geom_pos[g].copy(), rot.reshape(3, 3)))
        if not self.geoms:
            raise ValueError(f'body {body!r} of {self.path.name} has no geoms')
        names = {g.name: g for g in self.geoms}
        missing = [n for n in (FLOOR_GEOM,) + WALL_GEOMS if n not in names]
        if missing:
            raise ValueError(f'the truck in {self.path.name} lacks the bed geoms {missing}')
        floor = names[FLOOR_GEOM]
        walls = [names[n] for n in WALL_GEOMS]
        self.floor_top = float(floor.pos[2] + floor.size[2])
        self.wall_top = float(max(w.pos[2] + w.size[2] for w in walls))
        # The truck's highest point (the cab, 2.8 m): the bucket swings in over it.
        self.top = float(max(g.pos[2] + (g.size[2] if g.kind == BOX else g.size[1])
                             for g in self.geoms if abs(g.rot[2, 2]) > 0.999))
        # The bed's inside: the floor's extent less the walls that stand on it.
        lo = floor.pos[:2] - floor.size[:2]
        hi = floor.pos[:2] + floor.size[:2]
        for w in walls:
            wlo, whi = w.pos[:2] - w.size[:2], w.pos[:2] + w.size[:2]
            for axis in (0, 1):
                other = 1 - axis
                if whi[other] - wlo[other] < hi[other] - lo[other] - 1e-6:
                    continue  # the wall does not span the bed across this axis
                if wlo[axis] > floor.pos[axis]:
                    hi[axis] = min(hi[axis], wlo[axis])
                elif whi[axis] < floor.pos[axis]:
                    lo[axis] = max(lo[axis], whi[axis])
        self.bed_inside = np.array([[lo[0], hi[0]], [lo[1], hi[1]]])  # x, y ranges [m]
        corners = []
        for g in self.geoms:
            ext = g.size[:3] if g.kind == BOX else np.array([g.size[0], g.size[0], g.size[1]])
            for sx in (-1, 1):
                for sy in (-1, 1):
                    for sz in (-1, 1):
                        corners.append(g.pos + g.rot @ (ext * [sx, sy, sz]))
        corners = np.array(corners)
        self.footprint = np.array([[corners[:, 0].min(), corners[:, 0].max()],
                                   [corners[:, 1].min(), corners[:, 1].max()]])
        self.top = float(corners[:, 2].max())
        self.mesh = self._mesh()
        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(self.mesh))
        self._surface: Dict[float, Tuple[np.ndarray, np.ndarray]] = {}
        self._rings: Dict[Tuple[float, float], Tuple[np.ndarray, np.ndarray]] = {}

    # --- geometry -------------------------------------------------------------------------------
    def _mesh(self) -> o3d.geometry.TriangleMesh:
        mesh = o3d.geometry.TriangleMesh()
        for g in self.geoms:
            if g.kind == BOX:
                part = o3d.geometry.TriangleMesh.create_box(*(2.0 * g.size[:3]))
                part.translate(-g.size[:3])
            else:
                part = o3d.geometry.TriangleMesh.create_cylinder(g.size[0], 2.0 * g.size[1], 32)
            part.rotate(g.rot, center=np.zeros(3))
            part.translate(g.pos)
            mesh += part
        mesh.compute_triangle_normals()
        return mesh

    def inside_any(self, points: np.ndarray, margin: float = -0.002) -> np.ndarray:
        """Mask of points (N, 3) inside some geom by more than -margin [m]."""
        mask = np.zeros(len(points), dtype=bool)
        for g in self.geoms:
            local = (points - g.pos) @ g.rot
            mask |= _inside(local, g.kind, g.size, margin)
        return mask

    def surface(self, spacing: float = 0.04) -> Tuple[np.ndarray, np.ndarray]:
        """Grid samples (N, 3) of the truck's surface and their outward normals (truck frame).

        Samples inside another geom (faces buried in a neighbour) are left out.
        """
        key = round(spacing, 6)
        if key not in self._surface:
            pts, nrm = [], []
            for g in self.geoms:
                if g.kind == BOX:
                    p, n = _box_faces(g.size[:3], spacing)
                else:
                    p, n = _cylinder_surface(g.size[0], g.size[1], spacing)
                pts.append(g.pos + p @ g.rot.T)
                nrm.append(n @ g.rot.T)
            p, n = np.concatenate(pts), np.concatenate(nrm)
            keep = ~self.inside_any(p)
            self._surface[key] = (p[keep], n[keep])
        return self._surface[key]

    def ring(self, height: float, spacing: float = 0.01) -> Tuple[np.ndarray, np.ndarray]:
        """The outline of the truck's cross-section at `height` [m] above its frame's origin.

        Samples (N, 3) with z = height and their outward (horizontal) normals: what a planar
        laser whose scan plane is at that height can hit. Empty if the plane misses the truck.
        """
        key = (round(height, 4), round(spacing, 6))
        if key not in self._rings:
            pts, nrm = [], []
            for g in self.geoms:
                upright = abs(abs(g.rot[2, 2]) - 1.0) < 1e-9
                if g.kind == BOX:
                    reach = float(np.abs(g.rot[2]) @ g.size[:3])
                else:
                    reach = g.size[1] if upright else g.size[0]
                if abs(height - g.pos[2]) >= reach:
                    continue  # the plane misses this geom
                if not upright:
                    raise ValueError(f'truck geom {g.name}: a tilted geom crosses the scan plane '
                                     f'at {height:.2f} m; only upright boxes and cylinders are '
                                     'supported there')
                if g.kind == BOX:
                    a, b = g.size[0], g.size[1]
                    loc, n = [], []
                    for u in _grid(-a, a, spacing):
                        loc += [(u, -b), (u, b)]
                        n += [(0.0, -1.0), (0.0, 1.0)]
                    for v in _grid(-b, b, spacing):
                        loc += [(-a, v), (a, v)]
                        n += [(-1.0, 0.0), (1.0, 0.0)]
                    loc, n = np.array(loc), np.array(n)
                else:
                    k = max(8, int(math.ceil(2.0 * math.pi * g.size[0] / spacing)))
                    t = (np.arange(k) + 0.5) * 2.0 * math.pi / k
                    n = np.stack([np.cos(t), np.sin(t)], 1)
                    loc = g.size[0] * n
                rot2 = g.rot[:2, :2]
                p = np.column_stack([g.pos[:2] + loc @ rot2.T, np.full(len(loc), height)])
                pts.append(p)
                nrm.append(np.column_stack([n @ rot2.T, np.zeros(len(n))]))
            if pts:
                p, n = np.concatenate(pts), np.concatenate(nrm)
                keep = ~self.inside_any(p)
                self._rings[key] = (p[keep], n[keep])
            else:
                self._rings[key] = (np.zeros((0, 3)), np.zeros((0, 3)))
        return self._rings[key]

    # --- ray casting (truck frame) --------------------------------------------------------------
    def cast(self, origins: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        """Distance along each ray (origins, unit dirs: (N, 3), truck frame) to the truck; inf."""
        rays = np.concatenate([np.broadcast_to(origins, dirs.shape), dirs], axis=1)
        out = self._scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))
        return out['t_hit'].numpy().astype(float)

    def visible(self, points: np.ndarray, normals: np.ndarray, eye: np.ndarray,
                tol: float = 0.01) -> np.ndarray:
        """Mask of model samples (truck frame) seen from `eye`: facing it, and the first hit."""
        d = points - eye
        dist = np.linalg.norm(d, axis=1)
        facing = np.einsum('ij,ij->i', normals, -d) > 1e-6 * dist
        mask = np.zeros(len(points), dtype=bool)
        idx = np.nonzero(facing & (dist > 1e-6))[0]
        if len(idx):
            hit = self.cast(np.asarray(eye, dtype=float)[None, :], d[idx] / dist[idx, None])
            mask[idx] = hit >= dist[idx] - tol
        return mask
