"""Kinematics and rigid-body dynamics of the excavator (numpy + pinocchio, no rclpy).

The one machine model is mjcf/excavator.xml, loaded with pinocchio.buildModelFromMJCF. Every
number used here (joint placements, limits, inertias) comes from that model at construction.

Task space (the public contract), all in frame base_link:

* x, y, z [m]: the bucket pivot, i.e. the origin of body 'bucket' (the stick-bucket joint);
* q [rad]: the bucket's absolute pitch, q = boom_joint + stick_joint + bucket_joint (the three
  joints share the pitch axis +y; positive pitch rotates x towards -z).

The chain is swing (about z) + a planar two-link arm (boom, stick, about y) + bucket (about y).
IK therefore maps x, y, z to swing, boom and stick and maps q to the bucket joint. The solver is
a closed-form seed (swing from atan2, boom and stick from the law of cosines, bucket from q),
which enumerates the branches and so detects out-of-reach targets and joint-limit violations
exactly, followed by a Jacobian-inverse (Newton) refinement with damped least squares (DLS)
whose damping grows as the smallest singular value of the task Jacobian falls below a
threshold (Maciejewski-Klein / Chiaverini style). ``ik(..., start='seed')`` runs the DLS
Newton iterations from the seed itself and falls back to the closed-form seed only when they
do not converge inside the limits.

Conventions on bad input:

* wrong shapes raise ValueError, everywhere;
* NaN/inf raise ValueError in fk, jacobian, joint_velocities and the dynamics, but make ik,
  ik_trajectory and check_reach return success=False with a reason (they never raise on it).

The class keeps pinocchio Data buffers, so one instance must not be used from two threads at
once (create one per thread).
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Optional, Sequence, Tuple, Union
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin

from . import paths

JOINT_NAMES = ('swing_joint', 'boom_joint', 'stick_joint', 'bucket_joint')
TASK_DIMS = ('x', 'y', 'z', 'q')
BASE_FRAME = 'base_link'
BUCKET_FRAME = 'bucket'
# Payload point mass: the bucket cavity centre in the bucket body frame [m].
PAYLOAD_POINT = (0.8, 0.0, 0.4)

# A joint value this far past a limit [rad] counts as at the limit (and is clipped onto it):
# a target made by FK at a limit comes back from the closed form a few ulp past it.
LIMIT_TOL = 1e-10
# A target this much [m] farther than the stretched arm counts as at the stretched arm.
REACH_TOL = 1e-9
# A target closer than this [m] to the swing axis leaves swing undetermined (kept at the seed).
AXIS_TOL = 1e-9
# Below this tolerance [m, rad] the Newton refinement only chases rounding noise.
MIN_TOL = 1e-12
# Largest joint step of one Newton iteration [rad]: a trust region for far seeds.
MAX_STEP = 0.5
# Step [s] of the central difference along qd that gives Jdot qd (rounding ~1e-9 m/s^2).
JDOT_STEP = 1e-3

TWO_PI = 2.0 * math.pi
ArrayLike = Union[np.ndarray, Sequence[float]]


@dataclass
class IKResult:
    """Result of one IK solve.

    q: joint positions [rad] in JOINT_NAMES order; on failure the unchanged seed, so that a
      caller that ignores success holds its position instead of moving to a wrong point.
    success: True when the target is reached within tol and inside all joint limits.
    reason: one sentence: what was solved, or why not (which limit, how far out of reach).
    error: distance [m] between FK(q) and the target position (nan if not computed).
    pitch_error: |FK(q).q - target q| [rad], modulo 2 pi (nan if not computed).
    iterations: DLS Newton iterations used (0 when the closed-form seed already met tol).
    """

    q: np.ndarray
    success: bool
    reason: str
    error: float
    iterations: int
    pitch_error: float = float('nan')


@dataclass
class TrajectoryIK:
    """Result of IK along a trajectory of N task-space points.

    q: (N, 4) joint positions [rad]; rows of failing points are nan.
    qd: (N, 4) joint velocities [rad/s] = J^-1 v (zeros when no velocities were given; nan on
      failing rows).
    success: True when every point was solved inside the limits.
    bad_index: index of the first failing point, -1 if none.
    reason: one sentence about the first failing point (or a summary on success).
    """

    q: np.ndarray
    qd: np.ndarray
    success: bool
    bad_index: int
    reason: str


def _read_limits(mjcf_path: Path, joint_names: Sequence[str],
                 prefix: str = 'velocity_limit:') -> np.ndarray:
    """Return per-joint limits from <custom><numeric name='PREFIXJOINT'> of the MJCF.

    velocity_limit: [rad/s] (pinocchio's MJCF parser leaves velocityLimit at inf, so the
    numerics are read here); acceleration_limit: [rad/s^2]. Included files are followed; a
    joint without a numeric gets inf.
    """
    found = {}

    def visit(path: Path, depth: int = 0) -> None:
        if depth > 8:  # guard against include cycles
            return
        root = ET.parse(path).getroot()
        for numeric in root.iter('numeric'):
            name = numeric.get('name', '')
            if name.startswith(prefix):
                found[name[len(prefix):]] = float(numeric.get('data', 'inf').split()[0])
        for include in root.iter('include'):
            visit(path.parent / include.get('file', ''), depth + 1)

    visit(Path(mjcf_path))
    return np.array([found.get(name, math.inf) for name in joint_names])


def _fmt(values: Sequence[float]) -> str:
    return '(' + ', '.join(f'{v:.4g}' for v in values) + ')'


class ExcavatorKinematics:
    """FK, Jacobian, IK and RNEA dynamics of the excavator model.

    Attributes: joint_names (tuple), lower / upper position limits [rad] (swing is continuous:
    -inf / inf), velocity_limit [rad/s], acceleration_limit [rad/s^2] (planning), effort_limit
    [N*m], damping [N*m*s/rad], model / data (pinocchio), nominal
    (a mid-range pose [rad] used as the default seed), max_reach / min_reach [m] (boom foot to
    pivot, stretched / folded, ignoring the joint limits).
    """

    def __init__(self, mjcf_path: Optional[Union[str, Path]] = None,
                 sigma_threshold: float = 0.05) -> None:
        """Load the model and extract the kinematic constants of the chain.

        mjcf_path: the MJCF file (default: paths.model_path(), i.e. mjcf/excavator.xml).
        sigma_threshold: smallest singular value [m/rad] of the task Jacobian below which the
          DLS damping switches on.
        """
        self.mjcf_path = Path(mjcf_path) if mjcf_path is not None else paths.model_path()
        self.model = pin.buildModelFromMJCF(str(self.mjcf_path))
        self.data = self.model.createData()
        self.sigma_threshold = float(sigma_threshold)
        self.joint_names = JOINT_NAMES

        model = self.model
        jids = []
        for name in JOINT_NAMES:
            if not model.existJointName(name):
                raise ValueError(f'the model {self.mjcf_path} has no joint {name}')
            jids.append(model.getJointId(name))
        self._jids = jids
        self._idx_q = np.array([model.joints[j].idx_q for j in jids])
        if model.nq != 4 or list(self._idx_q) != [0, 1, 2, 3]:
            raise ValueError(f'expected a 4-joint chain in the order {JOINT_NAMES}, '
                             f'got nq = {model.nq} with indices {list(self._idx_q)}')
        self._base_fid = model.getFrameId(BASE_FRAME, pin.FrameType.BODY)
        self._bucket_fid = model.getFrameId(BUCKET_FRAME, pin.FrameType.BODY)
        if self._base_fid >= len(model.frames) or self._bucket_fid >= len(model.frames):
            raise ValueError(f'the model has no body frame {BASE_FRAME} or {BUCKET_FRAME}')

        self.lower = np.array(model.lowerPositionLimit, dtype=float)
        self.upper = np.array(model.upperPositionLimit, dtype=float)
        # A continuous joint is reported with infinite limits (pinocchio may use +-max float).
        for i in range(4):
            if self.upper[i] - self.lower[i] >= 1e300:
                self.lower[i], self.upper[i] = -math.inf, math.inf
        self.velocity_limit = _read_limits(self.mjcf_path, JOINT_NAMES)
        self.acceleration_limit = _read_limits(self.mjcf_path, JOINT_NAMES,
                                               'acceleration_limit:')
        self.effort_limit = np.array(model.effortLimit, dtype=float)
        self.damping = np.array(model.damping, dtype=float)
        self._extract_chain()

        # Mid-range pose: the default seed and the reference for branch choices.
        self.nominal = self._mid.copy()

        # A second model whose bucket inertia gets the payload point mass, so that self.model
        # is never mutated (see gravity_torques).
        self._payload_model = pin.Model(model)
        self._payload_data = self._payload_model.createData()
        self._bucket_inertia = pin.Inertia(model.inertias[jids[3]])
        self._payload_point = np.asarray(
            model.frames[self._bucket_fid].placement.act(np.array(PAYLOAD_POINT)), dtype=float)

    # ------------------------------------------------------------------------------------------
    # Model structure
    # ------------------------------------------------------------------------------------------
    def _extract_chain(self) -> None:
        """Read the joint placements from the pinocchio model and check the assumed structure.

        The closed form and the vectorised FK need: swing about base z, boom/stick/bucket about
        the turret's y, every placement without rotation. Translations may be any 3-vectors
        (a lateral offset is handled as a constant y offset of the arm plane).
        """
        model = self.model
        kinds = [model.joints[j].shortname() for j in self._jids]
        if kinds != ['JointModelRZ', 'JointModelRY', 'JointModelRY', 'JointModelRY']:
            raise ValueError(f'expected joint types RZ, RY, RY, RY for {JOINT_NAMES}, got {kinds}')
        parents = [model.parents[j] for j in self._jids]
        if parents[1:] != self._jids[:3]:
            raise ValueError(f'the joints {JOINT_NAMES} are not a serial chain')
        base = model.frames[self._base_fid]
        if base.parentJoint != model.parents[self._jids[0]]:
            raise ValueError(f'{BASE_FRAME} is not the parent body of {JOINT_NAMES[0]}')
        # Swing placement expressed in base_link (base_link may sit anywhere in its joint frame).
        swing = base.placement.inverse() * model.jointPlacements[self._jids[0]]
        bucket_frame = model.frames[self._bucket_fid]
        if bucket_frame.parentJoint != self._jids[3]:
            raise ValueError(f'body frame {BUCKET_FRAME} is not attached to {JOINT_NAMES[3]}')
        placements = [swing] + [model.jointPlacements[j] for j in self._jids[1:]]
        placements.append(bucket_frame.placement)
        for name, placement in zip(JOINT_NAMES + (BUCKET_FRAME,), placements):
            if not np.allclose(placement.rotation, np.eye(3), atol=1e-12):
                raise ValueError(f'the placement of {name} is rotated; the closed-form IK assumes'
                                 ' aligned frames (see mjcf/excavator.xml)')
        t = [np.array(p.translation, dtype=float) for p in placements]
        # p_s: swing axis point in base_link; t_boom: boom foot in the turret frame; t_stick:
        # boom tip in the boom frame; t_bucket: pivot joint in the stick frame; t_frame: bucket
        # body frame origin in the bucket joint frame (zero for this model).
        # Plain float tuples: the scalar (single-point) paths run several times faster on them
        # than on numpy scalars, and numpy broadcasts them just as well.
        self._ps, self._tb, self._t1, self._t2, self._tf = (tuple(map(float, v)) for v in t)
        self._dy = float(self._tb[1] + self._t1[1] + self._t2[1] + self._tf[1])
        # In the arm plane a vector (x, z) is the complex number x - i z, so that a positive
        # pitch rotation is a multiplication by exp(i angle).
        self._L1 = math.hypot(self._t1[0], self._t1[2])
        self._L2 = math.hypot(self._t2[0], self._t2[2])
        self._a1 = math.atan2(-self._t1[2], self._t1[0])
        self._a2 = math.atan2(-self._t2[2], self._t2[0])
        if self._L1 <= 0.0 or self._L2 <= 0.0:
            raise ValueError('boom or stick has zero length in the model')
        self.max_reach = self._L1 + self._L2
        self.min_reach = abs(self._L1 - self._L2)
        finite = np.isfinite(self.lower) & np.isfinite(self.upper)
        self._mid = np.zeros(4)
        self._mid[finite] = 0.5 * (self.lower[finite] + self.upper[finite])
        self._lo, self._hi = self.lower.tolist(), self.upper.tolist()
        self._mid_f = self._mid.tolist()

    def kinematic_constants(self) -> dict:
        """Return the chain constants read from the model [m] (used by the benchmark)."""
        return {'swing_origin': np.array(self._ps), 'boom_origin': np.array(self._tb),
                'stick_origin': np.array(self._t1), 'bucket_origin': np.array(self._t2),
                'bucket_frame': np.array(self._tf)}

    # ------------------------------------------------------------------------------------------
    # Validation helpers
    # ------------------------------------------------------------------------------------------
    @staticmethod
    def _vector(value: ArrayLike, name: str, unit: str, finite: bool = True) -> np.ndarray:
        arr = np.asarray(value, dtype=float)
        if arr.shape != (4,):
            raise ValueError(f'{name} must have shape (4,) {unit}, got shape {arr.shape}')
        if finite and not np.all(np.isfinite(arr)):
            raise ValueError(f'{name} must be finite, got {_fmt(arr)} {unit}')
        return arr

    @staticmethod
    def _matrix(value: ArrayLike, name: str, unit: str) -> np.ndarray:
        arr = np.asarray(value, dtype=float)
        if arr.ndim != 2 or arr.shape[1] != 4:
            raise ValueError(f'{name} must have shape (N, 4) {unit}, got shape {arr.shape}')
        return arr

    # ------------------------------------------------------------------------------------------
    # Forward kinematics and Jacobian
    # ------------------------------------------------------------------------------------------
    def fk(self, qj: ArrayLike) -> np.ndarray:
        """Return the task pose [x, y, z [m], q [rad]] of joint positions qj [rad] (pinocchio).

        Any finite qj is accepted, inside the limits or not; q is the plain sum
        boom + stick + bucket (not wrapped).
        """
        qj = self._vector(qj, 'qj', '[rad]')
        pin.forwardKinematics(self.model, self.data, qj)
        pin.updateFramePlacement(self.model, self.data, self._bucket_fid)
        pin.updateFramePlacement(self.model, self.data, self._base_fid)
        o_m_base = self.data.oMf[self._base_fid]
        pos = o_m_base.actInv(self.data.oMf[self._bucket_fid].translation)
        return np.array([pos[0], pos[1], pos[2], qj[1] + qj[2] + qj[3]])

    def fk_batch(self, Q: ArrayLike) -> np.ndarray:
        """Return the (N, 4) task poses of (N, 4) joint positions [rad] (vectorised numpy).

        Uses the constants read from the pinocchio model; agrees with fk() to rounding.
        """
        Q = self._matrix(Q, 'Q', '[rad]')
        if not np.all(np.isfinite(Q)):
            raise ValueError('Q must be finite')
        return self._fk_arrays(Q)

    def _fk_arrays(self, Q: np.ndarray) -> np.ndarray:
        s, b, st, bk = Q[:, 0], Q[:, 1], Q[:, 2], Q[:, 3]
        b2 = b + st
        qp = b2 + bk
        tb, t1, t2, tf = self._tb, self._t1, self._t2, self._tf
        cb, sb = np.cos(b), np.sin(b)
        c2, s2 = np.cos(b2), np.sin(b2)
        cq, sq = np.cos(qp), np.sin(qp)
        # w: the pivot in the turret frame; R_y(a) (x, y, z) = (x c + z s, y, -x s + z c).
        wx = tb[0] + t1[0] * cb + t1[2] * sb + t2[0] * c2 + t2[2] * s2 + tf[0] * cq + tf[2] * sq
        wz = tb[2] - t1[0] * sb + t1[2] * cb - t2[0] * s2 + t2[2] * c2 - tf[0] * sq + tf[2] * cq
        cs, ss = np.cos(s), np.sin(s)
        out = np.empty((Q.shape[0], 4))
        out[:, 0] = self._ps[0] + cs * wx - ss * self._dy
        out[:, 1] = self._ps[1] + ss * wx + cs * self._dy
        out[:, 2] = self._ps[2] + wz
        out[:, 3] = qp
        return out

    def _fk_scalar(self, s: float, b: float, st: float, bk: float) -> Tuple[float, ...]:
        # The same formula as _fk_arrays with math: an order of magnitude cheaper for one point.
        b2 = b + st
        qp = b2 + bk
        tb, t1, t2, tf = self._tb, self._t1, self._t2, self._tf
        cb, sb = math.cos(b), math.sin(b)
        c2, s2 = math.cos(b2), math.sin(b2)
        cq, sq = math.cos(qp), math.sin(qp)
        wx = tb[0] + t1[0] * cb + t1[2] * sb + t2[0] * c2 + t2[2] * s2 + tf[0] * cq + tf[2] * sq
        wz = tb[2] - t1[0] * sb + t1[2] * cb - t2[0] * s2 + t2[2] * c2 - tf[0] * sq + tf[2] * cq
        cs, ss = math.cos(s), math.sin(s)
        return (self._ps[0] + cs * wx - ss * self._dy, self._ps[1] + ss * wx + cs * self._dy,
                self._ps[2] + wz, qp)

    def jacobian(self, qj: ArrayLike) -> np.ndarray:
        """Return the (4, 4) task Jacobian d[x, y, z, q]/d[joints] [m/rad; rad/rad] (pinocchio).

        Rows x, y, z: the pivot's linear velocity in base_link per joint rate; row q: [0, 1, 1, 1].
        """
        qj = self._vector(qj, 'qj', '[rad]')
        jac6 = pin.computeFrameJacobian(self.model, self.data, qj, self._bucket_fid,
                                        pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        pin.updateFramePlacement(self.model, self.data, self._base_fid)
        rot = self.data.oMf[self._base_fid].rotation
        out = np.zeros((4, 4))
        out[:3] = rot.T @ jac6[:3]
        out[3, 1:] = 1.0
        return out

    def _jacobian_arrays(self, Q: np.ndarray) -> np.ndarray:
        """Vectorised analytic Jacobian (N, 4, 4) from the model constants."""
        s, b, st, bk = Q[:, 0], Q[:, 1], Q[:, 2], Q[:, 3]
        b2 = b + st
        qp = b2 + bk
        tb, t1, t2, tf = self._tb, self._t1, self._t2, self._tf
        cb, sb = np.cos(b), np.sin(b)
        c2, s2 = np.cos(b2), np.sin(b2)
        cq, sq = np.cos(qp), np.sin(qp)
        # d/da R_y(a) (x, y, z) = (-x s + z c, 0, -x c - z s), per link, in the turret frame.
        d1x, d1z = -t1[0] * sb + t1[2] * cb, -t1[0] * cb - t1[2] * sb
        d2x, d2z = -t2[0] * s2 + t2[2] * c2, -t2[0] * c2 - t2[2] * s2
        dfx, dfz = -tf[0] * sq + tf[2] * cq, -tf[0] * cq - tf[2] * sq
        wx = tb[0] + t1[0] * cb + t1[2] * sb + t2[0] * c2 + t2[2] * s2 + tf[0] * cq + tf[2] * sq
        cs, ss = np.cos(s), np.sin(s)
        J = np.zeros((Q.shape[0], 4, 4))
        J[:, 0, 0] = -ss * wx - cs * self._dy
        J[:, 1, 0] = cs * wx - ss * self._dy
        cols_x = (d1x + d2x + dfx, d2x + dfx, dfx)
        cols_z = (d1z + d2z + dfz, d2z + dfz, dfz)
        for k in range(3):
            J[:, 0, k + 1] = cs * cols_x[k]
            J[:, 1, k + 1] = ss * cols_x[k]
            J[:, 2, k + 1] = cols_z[k]
        J[:, 3, 1:] = 1.0
        return J

    def _jacobian_scalar(self, s: float, b: float, st: float, bk: float) -> np.ndarray:
        # _jacobian_arrays for one point with math (the Newton loop of ik() calls it).
        b2 = b + st
        qp = b2 + bk
        tb, t1, t2, tf = self._tb, self._t1, self._t2, self._tf
        cb, sb = math.cos(b), math.sin(b)
        c2, s2 = math.cos(b2), math.sin(b2)
        cq, sq = math.cos(qp), math.sin(qp)
        dfx, dfz = -tf[0] * sq + tf[2] * cq, -tf[0] * cq - tf[2] * sq
        d2x, d2z = -t2[0] * s2 + t2[2] * c2 + dfx, -t2[0] * c2 - t2[2] * s2 + dfz
        d1x, d1z = -t1[0] * sb + t1[2] * cb + d2x, -t1[0] * cb - t1[2] * sb + d2z
        wx = tb[0] + t1[0] * cb + t1[2] * sb + t2[0] * c2 + t2[2] * s2 + tf[0] * cq + tf[2] * sq
        cs, ss = math.cos(s), math.sin(s)
        return np.array([[-ss * wx - cs * self._dy, cs * d1x, cs * d2x, cs * dfx],
                         [cs * wx - ss * self._dy, ss * d1x, ss * d2x, ss * dfx],
                         [0.0, d1z, d2z, dfz],
                         [0.0, 1.0, 1.0, 1.0]])

    def _dls_solve(self, J: np.ndarray, v: np.ndarray, damping: float) -> np.ndarray:
        """Damped least squares J^T (J J^T + lambda^2 I)^-1 v for (N, 4, 4) J, (N, 4) v.

        lambda^2 = damping^2 (1 - (sigma_min / threshold)^2) when the smallest singular value is
        below the threshold, else 0 (then this is exactly J^-1 v).
        """
        if not damping > 0.0:
            # Zero damping would make a singular J J^T a LinAlgError instead of a finite answer.
            raise ValueError(f'damping must be > 0 [m/rad], got {damping}')
        # sigma_min >= |det J| / sigma_max^3 >= |det J| / |J|_F^3: where that cheap bound is
        # above the threshold no damping applies and J^-1 v is a plain solve. Only the rest pay
        # for an SVD (it was 60 % of the time of a 1000-point ik_trajectory).
        out = np.empty_like(v, dtype=float)
        frob = np.linalg.norm(J, axis=(1, 2))
        bound = np.abs(np.linalg.det(J)) / np.maximum(frob ** 3, 1e-300)
        safe = bound >= self.sigma_threshold
        if np.any(safe):
            out[safe] = np.linalg.solve(J[safe], v[safe][:, :, None])[:, :, 0]
        rest = ~safe
        if np.any(rest):
            Jr = J[rest]
            sigma_min = np.linalg.svd(Jr, compute_uv=False)[:, -1]
            ratio = np.minimum(sigma_min / self.sigma_threshold, 1.0)
            lam2 = damping * damping * (1.0 - ratio * ratio)
            A = Jr @ np.swapaxes(Jr, 1, 2)
            A[:, range(4), range(4)] += lam2[:, None]
            y = np.linalg.solve(A, v[rest][:, :, None])
            out[rest] = (np.swapaxes(Jr, 1, 2) @ y)[:, :, 0]
        return out

    def joint_velocities(self, qj: ArrayLike, task_vel: ArrayLike,
                         damping: float = 0.05) -> np.ndarray:
        """Return joint rates [rad/s] for task rates [m/s, rad/s] at qj [rad]: J^-1 v.

        Near a singularity (smallest singular value of J below sigma_threshold) it is the DLS
        solution with damping up to `damping` [m/rad], so it stays finite, e.g. with the arm
        stretched or the pivot on the swing axis.
        """
        qj = self._vector(qj, 'qj', '[rad]')
        v = self._vector(task_vel, 'task_vel', '[m/s, rad/s]')
        J = self.jacobian(qj)
        return self._dls_solve(J[None], v[None], damping)[0]

    def joint_rates(self, Q: np.ndarray, V: np.ndarray, A: Optional[np.ndarray] = None,
                    damping: float = 0.05) -> Tuple[np.ndarray, Optional[np.ndarray]]:
        """Joint rates along N solved points at once: (qd, qdd), each (N, 4).

        Q (N, 4) [rad]: joints that reach the task points; V, A (N, 4): the task rates and
        accelerations [m/s, rad/s; /s]. qd = J^-1 v (DLS near singularities, as in
        joint_velocities) and qdd = joint_accelerations(Q, qd, A); A None: qdd is None. Not
        checked, for speed (the planner's timing, control's checks).
        """
        J = self._jacobian_arrays(Q)
        qd = self._dls_solve(J, V, damping)
        if A is None:
            return qd, None
        return qd, self.joint_accelerations(Q, qd, A, damping, J)

    def joint_accelerations(self, Q: np.ndarray, Qd: np.ndarray, A: np.ndarray,
                            damping: float = 0.05,
                            J: Optional[np.ndarray] = None) -> np.ndarray:
        """qdd = J^-1 (a - Jdot qd) at N points (N, 4) [rad/s^2], for joint rates Qd [rad/s]
        and task accelerations A [m/s^2, rad/s^2]; Jdot qd is the second directional
        derivative of the FK along qd (a central difference, rounding about 1e-9 m/s^2)."""
        if J is None:
            J = self._jacobian_arrays(Q)
        h = JDOT_STEP
        jdot_qd = (self._fk_arrays(Q + h * Qd) - 2.0 * self._fk_arrays(Q)
                   + self._fk_arrays(Q - h * Qd)) / (h * h)
        return self._dls_solve(J, A - jdot_qd, damping)

    # ------------------------------------------------------------------------------------------
    # Inverse kinematics
    # ------------------------------------------------------------------------------------------
    def _into_limits(self, i: int, value: float) -> float:
        """Pick value + 2 pi k inside (or nearest to) the limits of joint i [rad]."""
        lo, hi = self._lo[i], self._hi[i]
        if not math.isfinite(lo):
            return value
        mid = self._mid_f[i]
        v = mid + math.remainder(value - mid, TWO_PI)
        # Tiny overshoot from rounding is put onto the limit (see LIMIT_TOL).
        if hi < v <= hi + LIMIT_TOL:
            v = hi
        elif lo - LIMIT_TOL <= v < lo:
            v = lo
        return v

    def _violation(self, i: int, value: float) -> float:
        return max(self._lo[i] - value, value - self._hi[i], 0.0)

    def _swing_from(self, phi: float, ref: float) -> float:
        if math.isfinite(self._lo[0]):
            return self._into_limits(0, phi)
        return ref + math.remainder(phi - ref, TWO_PI)

    def _closed_form(self, target: Sequence[float], seed: Sequence[float]):
        """Closed-form IK of one finite target; returns (q, problem sentence or '')."""
        x, y, z, qp = target
        lx, ly, lz = x - self._ps[0], y - self._ps[1], z - self._ps[2]
        r2 = lx * lx + ly * ly
        h2 = r2 - self._dy * self._dy
        notes = []
        if h2 < 0.0:
            return None, (f'target (x, y, z) = {_fmt(target[:3])} m is out of reach: it is '
                          f'{math.sqrt(r2):.4g} m from the swing axis, inside the lateral arm '
                          f'offset {abs(self._dy):.4g} m')
        wx = math.sqrt(h2)
        if r2 <= AXIS_TOL * AXIS_TOL:
            # On the swing axis every swing angle is a solution: keep the seed's (documented).
            s = self._swing_from(seed[0], seed[0])
            notes.append(f'it lies on the swing axis, where swing_joint is undetermined and was '
                         f'kept at the seed {s:.4g} rad')
        else:
            s = self._swing_from(math.atan2(ly, lx) - math.atan2(self._dy, wx), seed[0])
        tf = self._tf
        cq, sq = math.cos(qp), math.sin(qp)
        X = wx - self._tb[0] - (tf[0] * cq + tf[2] * sq)
        Z = lz - self._tb[2] - (-tf[0] * sq + tf[2] * cq)
        dist = math.hypot(X, Z)
        L1, L2 = self._L1, self._L2
        note = ('; ' + notes[0]) if notes else ''
        if dist > self.max_reach + REACH_TOL:
            return None, (f'target (x, y, z) = {_fmt(target[:3])} m is out of reach: it is '
                          f'{dist:.4g} m from the boom foot and the arm reaches at most '
                          f'{self.max_reach:.4g} m{note}')
        if dist < self.min_reach - REACH_TOL:
            return None, (f'target (x, y, z) = {_fmt(target[:3])} m is out of reach: it is '
                          f'{dist:.4g} m from the boom foot and the arm folds to no closer '
                          f'than {self.min_reach:.4g} m{note}')
        c = (dist * dist - L1 * L1 - L2 * L2) / (2.0 * L1 * L2)
        g = math.acos(min(1.0, max(-1.0, c)))
        # Both elbow branches; the one inside the stick limits wins (ties: +, documented).
        st_p = self._into_limits(2, g - self._a2 + self._a1)
        st_m = self._into_limits(2, -g - self._a2 + self._a1)
        st = st_m if self._violation(2, st_m) < self._violation(2, st_p) else st_p
        b = self._into_limits(1, math.atan2(-Z, X) - math.atan2(
            L1 * math.sin(self._a1) + L2 * math.sin(self._a2 + st),
            L1 * math.cos(self._a1) + L2 * math.cos(self._a2 + st)))
        bk = self._into_limits(3, qp - b - st)
        q = [s, b, st, bk]
        bad = []
        for i in (1, 2, 3, 0):
            v = q[i]
            if v > self._hi[i]:
                bad.append(f'{JOINT_NAMES[i]} = {v:.4g} rad, past its upper limit '
                           f'{self._hi[i]:.4g} rad')
            elif v < self._lo[i]:
                bad.append(f'{JOINT_NAMES[i]} = {v:.4g} rad, past its lower limit '
                           f'{self._lo[i]:.4g} rad')
        if bad:
            # Show q too when the bucket (the only joint that q drives) is involved.
            if any(item.startswith(JOINT_NAMES[3]) for item in bad):
                what = f'(x, y, z, q) = {_fmt(target)} [m, m, m, rad]'
            else:
                what = f'(x, y, z) = {_fmt(target[:3])} m'
            return q, f'target {what} needs ' + ' and '.join(bad) + note
        return q, ''

    def _residual(self, target: Sequence[float], q: Sequence[float]) -> Tuple[float, float]:
        p = self._fk_scalar(*q)
        err = math.sqrt((p[0] - target[0]) ** 2 + (p[1] - target[1]) ** 2
                        + (p[2] - target[2]) ** 2)
        return err, abs(math.remainder(p[3] - target[3], TWO_PI))

    def _newton(self, target: np.ndarray, q: Sequence[float], tol: float, max_iter: int,
                damping: float) -> Tuple[np.ndarray, float, float, int]:
        """DLS Newton iterations on one point from q; returns (q, err [m], pitch err, iters)."""
        if not damping > 0.0:
            raise ValueError(f'damping must be > 0 [m/rad], got {damping}')
        q = np.array(q, dtype=float)
        t = [float(v) for v in target]
        it = 0
        while True:
            p = self._fk_scalar(*q)
            e = [t[0] - p[0], t[1] - p[1], t[2] - p[2], math.remainder(t[3] - p[3], TWO_PI)]
            err = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
            perr = abs(e[3])
            if (err <= tol and perr <= tol) or it >= max_iter or not math.isfinite(err):
                return q, err, perr, it
            J = self._jacobian_scalar(*q)
            sigma_min = np.linalg.svd(J, compute_uv=False)[-1]
            if sigma_min >= self.sigma_threshold:
                dq = np.linalg.solve(J, e)
            else:
                # Same damping law as _dls_solve, written out for one point (speed).
                lam2 = damping * damping * (1.0 - (sigma_min / self.sigma_threshold) ** 2)
                dq = J.T @ np.linalg.solve(J @ J.T + lam2 * np.eye(4), e)
            step = float(np.max(np.abs(dq)))
            if step > MAX_STEP:
                dq *= MAX_STEP / step
            q += dq
            it += 1

    def ik(self, target: ArrayLike, q_seed: Optional[ArrayLike] = None, tol: float = 1e-9,
           max_iter: int = 30, damping: float = 0.05, start: str = 'closed_form') -> IKResult:
        """Solve joint positions [rad] for a task target [x, y, z [m], q [rad]].

        target: (4,) in base_link; q is taken modulo 2 pi (the pitch is an angle).
        q_seed: (4,) [rad], default self.nominal. Swing is chosen nearest to the seed's swing
          (continuity); on the swing axis, where swing is undetermined, the seed's swing is kept.
        tol: position [m] and pitch [rad] tolerance (at least MIN_TOL).
        max_iter: most DLS Newton iterations.
        damping: largest DLS damping [m/rad], used near singularities only.
        start: 'closed_form' (default): Newton refinement from the closed-form solution;
          'seed': Newton from q_seed, falling back to the closed form when it does not converge
          inside the limits.

        Never clamps: a target reachable only past a joint limit, or out of reach, or non-finite,
        gives success=False with a sentence naming the joint and limit / the reach, and q = the
        seed. Wrong shapes raise ValueError.
        """
        target = np.asarray(target, dtype=float)
        if target.shape != (4,):
            raise ValueError(f'target must have shape (4,) [m, m, m, rad], got {target.shape}')
        seed = self.nominal if q_seed is None else np.asarray(q_seed, dtype=float)
        if seed.shape != (4,):
            raise ValueError(f'q_seed must have shape (4,) [rad], got {seed.shape}')
        if start not in ('closed_form', 'seed'):
            raise ValueError(f"start must be 'closed_form' or 'seed', got {start!r}")
        tol = max(float(tol), MIN_TOL)
        t = target.tolist()
        if not all(math.isfinite(v) for v in t):
            return IKResult(seed.copy(), False, f'target {_fmt(t)} [m, m, m, rad] is not finite',
                            math.nan, 0)
        # Reduce q once (math.remainder is exact), so that huge pitch values stay consistent.
        t[3] = math.remainder(t[3], TWO_PI)
        target = np.array(t)
        sd = seed.tolist()
        if not all(math.isfinite(v) for v in sd):
            return IKResult(seed.copy(), False, f'q_seed {_fmt(sd)} [rad] is not finite',
                            math.nan, 0)

        iters = 0
        if start == 'seed':
            q, err, perr, iters = self._newton(target, seed, tol, max_iter, damping)
            if err <= tol and perr <= tol and np.all(np.isfinite(q)):
                ql = [self._swing_from(q[0], sd[0])]
                ql += [self._into_limits(i, q[i]) for i in (1, 2, 3)]
                if all(self._violation(i, ql[i]) == 0.0 for i in range(4)):
                    err, perr = self._residual(t, ql)
                    if err <= tol and perr <= tol:
                        return IKResult(np.array(ql), True, self._ok_sentence(err, perr, iters),
                                        err, iters, perr)
        q, problem = self._closed_form(t, sd)
        if problem:
            return IKResult(seed.copy(), False, problem, math.nan, iters)
        err, perr = self._residual(t, q)
        if err > tol or perr > tol:
            # The closed form is exact up to rounding; refine (matters only near singularities).
            qn, err, perr, more = self._newton(target, q, tol, max_iter, damping)
            iters += more
            q = [self._swing_from(qn[0], q[0])] + [self._into_limits(i, qn[i]) for i in (1, 2, 3)]
            if any(self._violation(i, q[i]) > 0.0 for i in range(4)) or err > tol or perr > tol:
                return IKResult(seed.copy(), False,
                                f'target {_fmt(t)} [m, m, m, rad]: DLS Newton did not converge '
                                f'inside the limits (error {err:.3g} m, {perr:.3g} rad after '
                                f'{iters} iterations)', err, iters, perr)
            err, perr = self._residual(t, q)
        return IKResult(np.array(q), True, self._ok_sentence(err, perr, iters), err, iters, perr)

    @staticmethod
    def _ok_sentence(err: float, perr: float, iters: int) -> str:
        return (f'solved: position error {err:.2g} m, pitch error {perr:.2g} rad after {iters} '
                'DLS Newton iterations')

    def ik_trajectory(self, positions: ArrayLike, velocities: Optional[ArrayLike] = None,
                      q_seed: Optional[ArrayLike] = None, tol: float = 1e-9, max_iter: int = 30,
                      damping: float = 0.05) -> TrajectoryIK:
        """IK of N task-space points [x, y, z [m], q [rad]] at once (vectorised numpy).

        positions: (N, 4); velocities: (N, 4) task rates [m/s, rad/s] or None (then qd = 0).
        q_seed: (4,) [rad], default self.nominal: the first point's swing is nearest to it and the
          swing is unwrapped along the trajectory (continuous across +-pi).
        Each point gets the closed-form solution and then vectorised DLS Newton iterations until
        tol; the result equals ik() applied point by point with the previous solution as seed.
        """
        P = self._matrix(positions, 'positions', '[m, m, m, rad]')
        n = P.shape[0]
        V = None
        if velocities is not None:
            V = self._matrix(velocities, 'velocities', '[m/s, m/s, m/s, rad/s]')
            if V.shape[0] != n:
                raise ValueError(f'velocities must have the same shape as positions {P.shape}, '
                                 f'got {V.shape}')
        seed = self.nominal if q_seed is None else np.asarray(q_seed, dtype=float)
        if seed.shape != (4,):
            raise ValueError(f'q_seed must have shape (4,) [rad], got {seed.shape}')
        tol = max(float(tol), MIN_TOL)
        nan_rows = np.full((n, 4), np.nan)
        if n == 0:
            return TrajectoryIK(np.zeros((0, 4)), np.zeros((0, 4)), True, -1, 'empty trajectory')
        if not np.all(np.isfinite(seed)):
            return TrajectoryIK(nan_rows, nan_rows.copy(), False, 0,
                                f'q_seed {_fmt(seed)} [rad] is not finite')

        finite = np.all(np.isfinite(P), axis=1)
        if V is not None:
            finite &= np.all(np.isfinite(V), axis=1)
        Pf = np.where(finite[:, None], P, 0.0)
        # Reduce q into [-pi, pi] exactly (fmod is exact), as ik() does.
        rq = np.fmod(Pf[:, 3], TWO_PI)
        Pf[:, 3] = rq - TWO_PI * (rq > math.pi) + TWO_PI * (rq < -math.pi)
        with np.errstate(over='ignore', invalid='ignore'):
            # Huge finite coordinates overflow to inf and are then reported as out of reach.
            Q, ok = self._closed_form_arrays(Pf, finite, seed)
        ok &= finite
        # Failing rows become nan at the end; until then keep them finite and out of the way.
        Q[~ok] = seed
        Pf[~ok] = 0.0

        # Vectorised DLS Newton refinement on the rows that are not yet within tol.
        for _ in range(max_iter):
            F = self._fk_arrays(Q)
            E = Pf - F
            E[:, 3] = np.remainder(E[:, 3] + math.pi, TWO_PI) - math.pi
            active = ok & ((np.linalg.norm(E[:, :3], axis=1) > tol) | (np.abs(E[:, 3]) > tol))
            if not np.any(active):
                break
            dQ = self._dls_solve(self._jacobian_arrays(Q[active]), E[active], damping)
            step = np.max(np.abs(dQ), axis=1, keepdims=True)
            Q[active] += dQ * np.minimum(1.0, MAX_STEP / np.maximum(step, 1e-300))
        for i in (1, 2, 3):
            # Newton may leave a joint a few ulp past a limit: put it back as ik() does.
            Q[:, i] = self._wrap_into_arrays(i, Q[:, i])
        F = self._fk_arrays(Q)
        E = Pf - F
        E[:, 3] = np.remainder(E[:, 3] + math.pi, TWO_PI) - math.pi
        ok &= (np.linalg.norm(E[:, :3], axis=1) <= tol) & (np.abs(E[:, 3]) <= tol)
        ok &= np.all((Q >= self.lower) & (Q <= self.upper), axis=1)

        qd = np.zeros((n, 4))
        if V is not None and np.any(ok):
            qd[ok] = self._dls_solve(self._jacobian_arrays(Q[ok]), V[ok], damping)
        if np.all(ok):
            return TrajectoryIK(Q, qd, True, -1, f'solved {n} points')
        bad = int(np.argmin(ok))
        Q[~ok] = np.nan
        qd[~ok] = np.nan
        prev = seed if bad == 0 or not ok[bad - 1] else Q[bad - 1]
        if V is not None and not np.all(np.isfinite(V[bad])):
            why = f'velocity {_fmt(V[bad])} [m/s, m/s, m/s, rad/s] is not finite'
        else:
            single = self.ik(P[bad], prev, tol=tol, max_iter=max_iter, damping=damping)
            why = single.reason if not single.success else (
                'the vectorised DLS Newton iterations did not converge there')
        n_bad = int(n - np.count_nonzero(ok))
        return TrajectoryIK(Q, qd, False, bad,
                            f'point {bad} of {n} fails ({n_bad} in all): {why}')

    def _wrap_into_arrays(self, i: int, v: np.ndarray) -> np.ndarray:
        if not math.isfinite(self.lower[i]):
            return v
        mid = self._mid[i]
        v = mid + (np.remainder(v - mid + math.pi, TWO_PI) - math.pi)
        hi, lo = self.upper[i], self.lower[i]
        v = np.where((v > hi) & (v <= hi + LIMIT_TOL), hi, v)
        return np.where((v < lo) & (v >= lo - LIMIT_TOL), lo, v)

    def _violation_arrays(self, i: int, v: np.ndarray) -> np.ndarray:
        return np.maximum(np.maximum(self.lower[i] - v, v - self.upper[i]), 0.0)

    def _closed_form_arrays(self, P: np.ndarray, finite: np.ndarray,
                            seed: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Vectorised _closed_form: (N, 4) joint positions and the reachable-in-limits mask."""
        x, y, z, qp = P[:, 0], P[:, 1], P[:, 2], P[:, 3]
        lx, ly, lz = x - self._ps[0], y - self._ps[1], z - self._ps[2]
        r2 = lx * lx + ly * ly
        h2 = r2 - self._dy * self._dy
        ok = h2 >= 0.0
        wx = np.sqrt(np.maximum(h2, 0.0))
        phi = np.arctan2(ly, lx) - np.arctan2(self._dy, wx)
        if math.isfinite(self.lower[0]):
            s = self._wrap_into_arrays(0, phi)
            s = np.where(r2 <= AXIS_TOL * AXIS_TOL, seed[0], s)
        else:
            # Unwrap along the trajectory, starting nearest the seed; on-axis and non-finite points
            # (swing undetermined) take the previous swing, as ik() chained would.
            usable = finite & (r2 > AXIS_TOL * AXIS_TOL)
            chain = np.concatenate(([seed[0]], phi))
            idx = np.where(np.concatenate(([True], usable)), np.arange(len(chain)), 0)
            chain = chain[np.maximum.accumulate(idx)]
            s = np.unwrap(chain)[1:]
        tf = self._tf
        cq, sq = np.cos(qp), np.sin(qp)
        X = wx - self._tb[0] - (tf[0] * cq + tf[2] * sq)
        Z = lz - self._tb[2] - (-tf[0] * sq + tf[2] * cq)
        dist = np.hypot(X, Z)
        ok &= (dist <= self.max_reach + REACH_TOL) & (dist >= self.min_reach - REACH_TOL)
        L1, L2 = self._L1, self._L2
        c = (dist * dist - L1 * L1 - L2 * L2) / (2.0 * L1 * L2)
        g = np.arccos(np.clip(c, -1.0, 1.0))
        st_p = self._wrap_into_arrays(2, g - self._a2 + self._a1)
        st_m = self._wrap_into_arrays(2, -g - self._a2 + self._a1)
        st = np.where(self._violation_arrays(2, st_m) < self._violation_arrays(2, st_p),
                      st_m, st_p)
        b = self._wrap_into_arrays(1, np.arctan2(-Z, X) - np.arctan2(
            L1 * math.sin(self._a1) + L2 * np.sin(self._a2 + st),
            L1 * math.cos(self._a1) + L2 * np.cos(self._a2 + st)))
        bk = self._wrap_into_arrays(3, qp - b - st)
        Q = np.stack((s, b, st, bk), axis=1)
        ok &= np.all((Q >= self.lower) & (Q <= self.upper), axis=1)
        return Q, ok

    def check_reach(self, positions: ArrayLike,
                    q_seed: Optional[ArrayLike] = None) -> Tuple[bool, int, str]:
        """Return (ok, bad_index, reason) for (N, 4) task points [m, m, m, rad] (planner aid).

        ok is True when every point is reachable inside the joint limits; bad_index is the first
        failing point (-1 if none) and reason says why it fails.
        """
        res = self.ik_trajectory(positions, None, q_seed)
        return res.success, res.bad_index, res.reason

    # ------------------------------------------------------------------------------------------
    # Dynamics (pinocchio RNEA on the same model)
    # ------------------------------------------------------------------------------------------
    def _model_with_payload(self, payload_kg: float, point=None):
        """Return (model, data) with the payload point mass added to the bucket body.

        The payload is a point mass at PAYLOAD_POINT of the bucket frame (or at `point`, the
        bucket frame [m]); it is added to the bucket joint's spatial inertia of a private copy
        of the model, so self.model stays the bare machine.
        """
        payload_kg = float(payload_kg)
        if not math.isfinite(payload_kg) or payload_kg < 0.0:
            raise ValueError(f'payload_kg must be finite and >= 0 [kg], got {payload_kg}')
        if payload_kg == 0.0:
            return self.model, self.data
        where = self._payload_point if point is None else np.asarray(
            self.model.frames[self._bucket_fid].placement.act(np.asarray(point, dtype=float)))
        self._payload_model.inertias[self._jids[3]] = self._bucket_inertia + pin.Inertia(
            payload_kg, where, np.zeros((3, 3)))
        return self._payload_model, self._payload_data

    def gravity_torques(self, qj: ArrayLike, payload_kg: float = 0.0) -> np.ndarray:
        """Return the joint torques [N*m] that hold qj [rad] against gravity (RNEA, unclipped).

        payload_kg [kg]: a point mass at the bucket cavity centre (bucket frame (0.8, 0, 0.4) m).
        Sign: the torque the actuators must apply (MuJoCo's qfrc_bias at zero velocity).
        """
        qj = self._vector(qj, 'qj', '[rad]')
        model, data = self._model_with_payload(payload_kg)
        return np.array(pin.computeGeneralizedGravity(model, data, qj))

    def inverse_dynamics(self, qj: ArrayLike, qd: ArrayLike, qdd: ArrayLike,
                         payload_kg: float = 0.0, include_damping: bool = False) -> np.ndarray:
        """Return tau [N*m] = M(q) qdd + C(q, qd) qd + g(q) by RNEA (unclipped).

        qj [rad], qd [rad/s], qdd [rad/s^2]. M includes the joint armature (reflected actuator
        inertia) of the MJCF, as MuJoCo's does. The MJCF joint damping [N*m*s/rad] (a passive
        force in the simulator) is added as damping * qd only with include_damping=True.
        """
        qj = self._vector(qj, 'qj', '[rad]')
        qd = self._vector(qd, 'qd', '[rad/s]')
        qdd = self._vector(qdd, 'qdd', '[rad/s^2]')
        model, data = self._model_with_payload(payload_kg)
        tau = np.array(pin.rnea(model, data, qj, qd, qdd))
        if include_damping:
            tau += np.asarray(self.model.damping) * qd
        return tau

    def path_dynamics(self, Q: np.ndarray, Qs: np.ndarray, Qss: np.ndarray,
                      payload_kg: float = 0.0) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The efforts along a joint path q(s) as (a, b, c), each (N, 4) [N*m]: for a timing s(t),
        tau = a sddot + b sdot^2 + c (without the joint damping).

        Q (N, 4) [rad], Qs = dq/ds, Qss = d2q/ds2 (finite; not checked, for speed: the planner's
        time-optimal timing calls it on every plan). a = M(q) q_s, b = M(q) q_ss + C(q, q_s) q_s,
        c = g(q), by three RNEA calls a point on the model with payload_kg in the bucket.
        """
        model, data = self._model_with_payload(payload_kg)
        rnea = pin.rnea
        zero = np.zeros(4)
        n = len(Q)
        a, b, c = np.empty((n, 4)), np.empty((n, 4)), np.empty((n, 4))
        for i in range(n):
            q = Q[i]
            g = rnea(model, data, q, zero, zero)
            c[i] = g
            a[i] = rnea(model, data, q, zero, Qs[i])
            b[i] = rnea(model, data, q, Qs[i], Qss[i])
        a -= c
        b -= c
        return a, b, c

    def inverse_dynamics_batch(self, Q: np.ndarray, Qd: np.ndarray, Qdd: np.ndarray,
                               payload_kg: float = 0.0,
                               include_damping: bool = False,
                               payload_point: Optional[Sequence[float]] = None) -> np.ndarray:
        """inverse_dynamics of N points at once, (N, 4) [N*m]; the inputs are not checked.
        payload_point: where the payload's point mass is, the bucket frame [m] (default
        PAYLOAD_POINT, the cavity's centre)."""
        model, data = self._model_with_payload(payload_kg, payload_point)
        rnea = pin.rnea
        tau = np.empty((len(Q), 4))
        for i in range(len(Q)):
            tau[i] = rnea(model, data, Q[i], Qd[i], Qdd[i])
        if include_damping:
            tau += self.damping * Qd
        return tau

    def clip_effort(self, tau: ArrayLike) -> np.ndarray:
        """Return tau [N*m] clipped to +-effort_limit (the only place efforts are clipped)."""
        tau = self._vector(tau, 'tau', '[N*m]', finite=False)
        return np.clip(tau, -self.effort_limit, self.effort_limit)
