"""The machine as perception needs it (no rclpy): sensor mounts and the machine's own volume.

Everything comes from the one description model, excavator_description/mjcf/excavator.xml, read
with MuJoCo: the laser sites and the stereo cameras (their poses relative to the turret), and
the geoms of every body (tracks, house, boom, stick, bucket). Given the joint positions, MuJoCo's
forward kinematics places them in base_link, so that

* a scan or an image is put into base_link with the swing angle at its stamp, and
* points on the machine itself (the arm in front of the lasers and the cameras, the payload in
  the bucket) are found and removed before the truck is looked for.

One instance keeps one MjData: use it from one thread at a time (make one per thread).
"""
from dataclasses import dataclass
import math
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple, Union

from excavator_description.paths import model_path
import mujoco
import numpy as np

JOINT_NAMES = ('swing_joint', 'boom_joint', 'stick_joint', 'bucket_joint')
BASE_BODY = 'base_link'
# MuJoCo's camera frame has x right, y up and looks along -z; the ROS optical frame (x right,
# y down, z forward) flips y and z (as excavator_sim.sensors.StereoRig.camera_pose does).
OPTICAL_FROM_MUJOCO = np.diag([1.0, -1.0, -1.0])
# Payload heaped in the bucket: a box in the bucket frame [m] around the cavity (x 0.12..1.49,
# z 0..0.8 in the model) that reaches 0.5 m past the mouth (local -z), where a heap sticks out.
PAYLOAD_BOX = ((0.8, 0.0, 0.2), (0.85, 0.65, 0.7))  # centre, half sizes


@dataclass
class GeomVolume:
    """One geom of the machine: MuJoCo type and size, its body, and the pose in base_link."""

    name: str
    body: str
    kind: int                 # mujoco.mjtGeom value
    size: np.ndarray          # MuJoCo geom size [m]
    pos: np.ndarray           # (3,) in base_link [m]
    rot: np.ndarray           # (3, 3) columns: the geom axes in base_link


def _inside(local: np.ndarray, kind: int, size: np.ndarray, margin: float) -> np.ndarray:
    """Points (N, 3) in a geom's frame that lie within `margin` [m] of its volume."""
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        return np.all(np.abs(local) <= size[:3] + margin, axis=1)
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return np.linalg.norm(local, axis=1) <= size[0] + margin
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        z = np.clip(local[:, 2], -size[1], size[1])
        d = np.linalg.norm(local - np.stack([np.zeros_like(z), np.zeros_like(z), z], 1), axis=1)
        return d <= size[0] + margin
    if kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return (np.hypot(local[:, 0], local[:, 1]) <= size[0] + margin) & \
            (np.abs(local[:, 2]) <= size[1] + margin)
    if kind == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        return np.linalg.norm(local / (size[:3] + margin), axis=1) <= 1.0
    raise ValueError(f'geom type {kind} is not supported by the self filter')


class MachineModel:
    """Sensor mounts and the machine's volume at given joint positions, from the MJCF model."""

    def __init__(self, mjcf: Optional[Union[str, Path]] = None):
        self.path = Path(mjcf) if mjcf else model_path()
        self.model = mujoco.MjModel.from_xml_path(str(self.path))
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.qadr = np.array([m.joint(j).qposadr[0] for j in JOINT_NAMES])
        self.base_id = m.body(BASE_BODY).id
        self.bucket_id = m.body('bucket').id
        self.joints = np.zeros(4)
        self.set_joints(self.joints)

    # --- kinematics -----------------------------------------------------------------------------
    def set_joints(self, q: Sequence[float]) -> None:
        """Place every body for joint positions q [rad] in JOINT_NAMES order."""
        q = np.asarray(q, dtype=float)
        if q.shape != (4,) or not np.all(np.isfinite(q)):
            raise ValueError(f'expected 4 finite joint positions [rad], got {q.tolist()}')
        self.joints = q.copy()
        self.data.qpos[self.qadr] = q
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)  # camera poses

    def _in_base(self, pos: np.ndarray, rot: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        d = self.data
        rb = d.xmat[self.base_id].reshape(3, 3)
        pb = d.xpos[self.base_id]
        return rb.T @ (pos - pb), rb.T @ rot

    def site_pose(self, name: str) -> Tuple[np.ndarray, np.ndarray]:
        """Return a site's position [m] and rotation (columns: its axes) in base_link."""
        try:
            sid = self.model.site(name).id
        except KeyError:
            raise KeyError(f'the model {self.path.name} has no site {name!r}') from None
        d = self.data
        return self._in_base(d.site_xpos[sid].copy(), d.site_xmat[sid].reshape(3, 3).copy())

    def bucket_pose(self) -> Tuple[np.ndarray, np.ndarray]:
        """The bucket body's frame (the one excavator_common's BUCKET_CUT_BOX is in): its
        origin [m] and rotation in base_link."""
        d, b = self.data, self.bucket_id
        return self._in_base(d.xpos[b].copy(), d.xmat[b].reshape(3, 3).copy())

    def has_site(self, name: str) -> bool:
        try:
            self.model.site(name)
            return True
        except KeyError:
            return False

    def optical_pose(self, camera: str) -> Tuple[np.ndarray, np.ndarray]:
        """Return a camera's optical frame (x right, y down, z forward) in base_link."""
        try:
            cid = self.model.camera(camera).id
        except KeyError:
            raise KeyError(f'the model {self.path.name} has no camera {camera!r}') from None
        d = self.data
        rot = d.cam_xmat[cid].reshape(3, 3) @ OPTICAL_FROM_MUJOCO
        return self._in_base(d.cam_xpos[cid].copy(), rot)

    # --- the machine's own volume ---------------------------------------------------------------
    def geoms(self) -> List[GeomVolume]:
        """Every geom of the machine, placed at the current joints."""
        m, d = self.model, self.data
        out = []
        for g in range(m.ngeom):
            pos, rot = self._in_base(d.geom_xpos[g].copy(), d.geom_xmat[g].reshape(3, 3).copy())
            out.append(GeomVolume(m.geom(g).name, m.body(m.geom_bodyid[g]).name,
                                  int(m.geom_type[g]), m.geom_size[g].copy(), pos, rot))
        return out

    def body_geoms_local(self, body: str) -> List[Tuple[int, np.ndarray, np.ndarray,
                                                        np.ndarray]]:
        """The geoms of one body in that body's frame: (type, size, pos, rot) each."""
        m = self.model
        bid = m.body(body).id
        out = []
        for g in range(m.ngeom):
            if m.geom_bodyid[g] != bid:
                continue
            rot = np.zeros(9)
            mujoco.mju_quat2Mat(rot, m.geom_quat[g])
            out.append((int(m.geom_type[g]), m.geom_size[g].copy(), m.geom_pos[g].copy(),
                        rot.reshape(3, 3)))
        return out

    def outlines(self, bodies: Sequence[str], margin: float = 0.05,
                 payload: bool = True) -> List[np.ndarray]:
        """Surface points (N, 3) in base_link of each geom of `bodies` (and the payload box),
        grown by margin [m]: projected into an image, their hulls cover the machine."""
        out = []
        for v in self.geoms():
            if v.body in bodies:
                out.append(v.pos + geom_outline(v.kind, v.size, margin) @ v.rot.T)
        if payload and 'bucket' in bodies:
            d = self.data
            rb = d.xmat[self.bucket_id].reshape(3, 3)
            centre, half = (np.array(v) for v in PAYLOAD_BOX)
            pos, rot = self._in_base(d.xpos[self.bucket_id] + rb @ centre, rb.copy())
            out.append(pos + geom_outline(mujoco.mjtGeom.mjGEOM_BOX, half, margin) @ rot.T)
        return out

    def self_mask(self, points: np.ndarray, margin: float = 0.15,
                  payload: bool = True) -> np.ndarray:
        """Return a bool mask of the points (N, 3) in base_link that lie on the machine.

        A point within `margin` [m] of any geom of the machine counts, and so does a point in
        the payload box over the bucket's mouth (PAYLOAD_BOX) when `payload` is set.
        """
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        mask = np.zeros(len(pts), dtype=bool)
        if not len(pts):
            return mask
        volumes = [(v.kind, v.size, v.pos, v.rot) for v in self.geoms()]
        if payload:
            d = self.data
            rb = d.xmat[self.bucket_id].reshape(3, 3)
            centre, half = (np.array(v) for v in PAYLOAD_BOX)
            pos, rot = self._in_base(d.xpos[self.bucket_id] + rb @ centre, rb.copy())
            volumes.append((mujoco.mjtGeom.mjGEOM_BOX, half, pos, rot))
        for kind, size, pos, rot in volumes:
            reach = float(np.max(size[:3])) * 2.0 + margin
            near = np.all(np.abs(pts - pos) <= reach + 1e-9, axis=1) & ~mask
            if not near.any():
                continue
            local = (pts[near] - pos) @ rot
            hit = _inside(local, kind, size, margin)
            idx = np.nonzero(near)[0]
            mask[idx[hit]] = True
        return mask


def joints_from_state(names: Sequence[str], positions: Sequence[float]) -> Optional[np.ndarray]:
    """Pick the 4 machine joints out of a JointState's names/positions; None if one is missing."""
    index: Dict[str, int] = {n: i for i, n in enumerate(names)}
    if len(positions) < len(names) or any(j not in index for j in JOINT_NAMES):
        return None
    return np.array([positions[index[j]] for j in JOINT_NAMES], dtype=float)


class JointHistory:
    """The last few seconds of joint positions, to look the swing up at a sensor's stamp.

    A scan stamped between two joint states gets the linear interpolation; one stamped after
    the newest gets the newest if it is within `max_extrapolation` [s], else None.
    """

    def __init__(self, horizon: float = 2.0, max_extrapolation: float = 0.1):
        self.horizon = horizon
        self.max_extrapolation = max_extrapolation
        self._t: List[float] = []
        self._q: List[np.ndarray] = []

    def add(self, t: float, q: np.ndarray) -> None:
        if self._t and t < self._t[-1]:  # time jumped back (a sim reset, a bag replayed again)
            self._t, self._q = [], []
        self._t.append(t)
        self._q.append(np.asarray(q, dtype=float))
        while self._t and self._t[-1] - self._t[0] > self.horizon:
            del self._t[0], self._q[0]

    def latest(self) -> Optional[Tuple[float, np.ndarray]]:
        return (self._t[-1], self._q[-1]) if self._t else None

    def at(self, t: float) -> Optional[np.ndarray]:
        """Joint positions [rad] at sim time t [s], or None if unknown there."""
        ts = self._t
        if not ts:
            return None
        if t >= ts[-1]:
            return self._q[-1].copy() if t - ts[-1] <= self.max_extrapolation else None
        if t < ts[0]:
            return self._q[0].copy() if ts[0] - t <= self.max_extrapolation else None
        i = int(np.searchsorted(ts, t, side='right'))
        t0, t1 = ts[i - 1], ts[i]
        w = 0.0 if t1 <= t0 else (t - t0) / (t1 - t0)
        return (1.0 - w) * self._q[i - 1] + w * self._q[i]


def _box_points(half: np.ndarray, n: int = 5) -> np.ndarray:
    g = np.linspace(-1.0, 1.0, n)
    pts = []
    for axis in range(3):
        u, v = [i for i in range(3) if i != axis]
        gu, gv = np.meshgrid(g, g, indexing='ij')
        for sign in (-1.0, 1.0):
            p = np.zeros((gu.size, 3))
            p[:, u], p[:, v], p[:, axis] = gu.ravel(), gv.ravel(), sign
            pts.append(p)
    return np.concatenate(pts) * half


def _round_points(radius: float, half: float, n_along: int = 12, n_around: int = 12,
                  caps: bool = True) -> np.ndarray:
    """Surface points of a capsule (caps=True) or a cylinder about local z."""
    a = np.linspace(0.0, 2.0 * math.pi, n_around, endpoint=False)
    ring = np.column_stack([radius * np.cos(a), radius * np.sin(a)])
    pts = [np.column_stack([ring, np.full(n_around, z)])
           for z in np.linspace(-half, half, n_along)]
    for sign in (-1.0, 1.0):
        if caps:
            for el in np.linspace(0.3, 1.5, 4):
                r = radius * math.cos(el)
                pts.append(np.column_stack([r * np.cos(a), r * np.sin(a),
                                            np.full(n_around, sign * (half + radius
                                                                      * math.sin(el)))]))
        else:
            pts.append(np.column_stack([0.5 * ring, np.full(n_around, sign * half)]))
    return np.concatenate(pts)


def geom_outline(kind: int, size: np.ndarray, margin: float = 0.0) -> np.ndarray:
    """Surface points (N, 3) of a geom in its own frame, grown by margin [m]."""
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        return _box_points(size[:3] + margin)
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return _round_points(size[0] + margin, size[1])
    if kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return _round_points(size[0] + margin, size[1] + margin, caps=False)
    if kind in (mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_ELLIPSOID):
        r = size[:3] if kind == mujoco.mjtGeom.mjGEOM_ELLIPSOID else np.full(3, size[0])
        return _round_points(1.0, 0.0) * (r + margin)
    raise ValueError(f'geom type {kind} is not supported')
