"""The state publisher's core (no rclpy): a URDF's tree of joints, and their transforms.

    tree = RobotTree.from_urdf(mjcf_to_urdf())
    tree.static()                          # fixed joints: [Transform(parent, child, t, q), ...]
    moving, missing = tree.moving(['swing_joint', ...], [0.1, ...])   # [rad] or [m]

As robot_state_publisher does, the transforms come from the URDF itself, the document published
on /robot_description, so that what a viewer draws and /tf cannot disagree. A joint's transform
takes its parent link's frame to its child link's frame:

    T = T_origin * R(axis, q)           revolute and continuous joints, q [rad]
    T = T_origin * Trans(axis * q)      prismatic joints, q [m]

with T_origin from the joint's `<origin xyz rpy>` (R = Rz(yaw) Ry(pitch) Rx(roll)) and the axis
in the child frame. Quaternions are (x, y, z, w), geometry_msgs' order.
"""
from dataclasses import dataclass
import math
from typing import Dict, List, Optional, Sequence, Tuple
import xml.etree.ElementTree as ET

import numpy as np

Vec3 = Tuple[float, float, float]
Quat = Tuple[float, float, float, float]
MOVING = ('revolute', 'continuous', 'prismatic')


@dataclass(frozen=True)
class Transform:
    """The pose of frame `child` in frame `parent`: translation [m], rotation (x, y, z, w)."""

    parent: str
    child: str
    translation: Vec3
    rotation: Quat


def quat_mul(a: Sequence[float], b: Sequence[float]) -> Quat:
    """Hamilton product a * b of quaternions (x, y, z, w)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def quat_rotate(q: Sequence[float], v: Sequence[float]) -> Vec3:
    """v rotated by the unit quaternion q (x, y, z, w)."""
    x, y, z, w = q
    # v + 2 w (u x v) + 2 u x (u x v), u = (x, y, z)
    cx, cy, cz = y * v[2] - z * v[1], z * v[0] - x * v[2], x * v[1] - y * v[0]
    return (v[0] + 2.0 * (w * cx + y * cz - z * cy),
            v[1] + 2.0 * (w * cy + z * cx - x * cz),
            v[2] + 2.0 * (w * cz + x * cy - y * cx))


def rpy_to_quat(roll: float, pitch: float, yaw: float) -> Quat:
    """URDF's fixed-axis roll, pitch, yaw [rad] as a quaternion: Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(roll / 2.0), math.sin(roll / 2.0)
    cp, sp = math.cos(pitch / 2.0), math.sin(pitch / 2.0)
    cy, sy = math.cos(yaw / 2.0), math.sin(yaw / 2.0)
    return (sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy)


def axis_angle_quat(axis: Sequence[float], angle: float) -> Quat:
    """The rotation by `angle` [rad] about the unit `axis`."""
    s = math.sin(angle / 2.0)
    return (axis[0] * s, axis[1] * s, axis[2] * s, math.cos(angle / 2.0))


def compose(a: Transform, b: Transform) -> Transform:
    """a then b: the pose of b.child in a.parent (b.parent must be a.child)."""
    if b.parent != a.child:
        raise ValueError(f'cannot compose {a.parent}->{a.child} with {b.parent}->{b.child}')
    t = quat_rotate(a.rotation, b.translation)
    return Transform(a.parent, b.child,
                     (a.translation[0] + t[0], a.translation[1] + t[1], a.translation[2] + t[2]),
                     quat_mul(a.rotation, b.rotation))


def to_matrix(t: Transform) -> np.ndarray:
    """The 4x4 homogeneous matrix of a transform."""
    x, y, z, w = t.rotation
    m = np.eye(4)
    m[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                 [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                 [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]
    m[:3, 3] = t.translation
    return m


def _floats(text: Optional[str], n: int, what: str) -> Tuple[float, ...]:
    if text is None:
        return (0.0,) * n
    values = tuple(float(v) for v in text.split())
    if len(values) != n or not all(math.isfinite(v) for v in values):
        raise ValueError(f'{what} must be {n} finite numbers, got {text!r}')
    return values


@dataclass(frozen=True)
class Joint:
    """One URDF joint: its type, its two links, its origin and (moving joints) its axis."""

    name: str
    kind: str
    parent: str
    child: str
    origin_xyz: Vec3
    origin_rot: Quat
    axis: Vec3

    def transform(self, position: float = 0.0) -> Transform:
        """The child frame in the parent frame at `position` [rad] or [m]."""
        if self.kind in ('revolute', 'continuous'):
            return Transform(self.parent, self.child, self.origin_xyz,
                             quat_mul(self.origin_rot, axis_angle_quat(self.axis, position)))
        if self.kind == 'prismatic':
            d = quat_rotate(self.origin_rot, [a * position for a in self.axis])
            o = self.origin_xyz
            return Transform(self.parent, self.child, (o[0] + d[0], o[1] + d[1], o[2] + d[2]),
                             self.origin_rot)
        return Transform(self.parent, self.child, self.origin_xyz, self.origin_rot)


class RobotTree:
    """The joints of a URDF, fixed and moving, with the transforms they give."""

    def __init__(self, joints: Sequence[Joint], root: str):
        self.joints = list(joints)
        self.root = root
        self.moving_joints: Dict[str, Joint] = {j.name: j for j in self.joints
                                                if j.kind in MOVING}
        self.fixed_joints = [j for j in self.joints if j.kind == 'fixed']

    @classmethod
    def from_urdf(cls, xml: str) -> 'RobotTree':
        """Read a URDF document. Raises ValueError, naming the element, on what it cannot use:
        floating and planar joints, a link with two parents, a tree with several roots."""
        try:
            robot = ET.fromstring(xml)
        except ET.ParseError as exc:
            raise ValueError(f'the robot description is not XML: {exc}') from None
        if robot.tag != 'robot':
            raise ValueError(f'the robot description is a <{robot.tag}>, not a <robot>')
        links = [e.get('name') for e in robot.findall('link')]
        joints = []
        parent_of: Dict[str, str] = {}
        for e in robot.findall('joint'):
            name, kind = e.get('name'), e.get('type')
            parent, child = e.find('parent'), e.find('child')
            if parent is None or child is None:
                raise ValueError(f'joint {name} lacks a <parent> or a <child>')
            p, c = parent.get('link'), child.get('link')
            if kind not in MOVING + ('fixed',):
                raise ValueError(f'joint {name} is {kind}; the state publisher takes revolute, '
                                 'continuous, prismatic and fixed joints')
            if c in parent_of:
                raise ValueError(f'link {c} is the child of two joints')
            parent_of[c] = p
            origin = e.find('origin')
            xyz = _floats(origin.get('xyz') if origin is not None else None, 3,
                          f'joint {name} origin xyz')
            rpy = _floats(origin.get('rpy') if origin is not None else None, 3,
                          f'joint {name} origin rpy')
            axis_e = e.find('axis')
            axis = _floats(axis_e.get('xyz') if axis_e is not None else '1 0 0', 3,
                           f'joint {name} axis')
            norm = math.sqrt(sum(a * a for a in axis))
            if kind in MOVING and norm == 0.0:
                raise ValueError(f'joint {name} has a zero axis')
            axis = tuple(a / norm for a in axis) if norm else axis
            joints.append(Joint(name, kind, p, c, xyz, rpy_to_quat(*rpy), axis))
        roots = [link for link in links if link not in parent_of]
        if len(roots) != 1:
            raise ValueError(f'the robot description has {len(roots)} root links {roots}; '
                             'it needs one')
        return cls(joints, roots[0])

    def static(self) -> List[Transform]:
        """The transforms of the fixed joints (for /tf_static)."""
        return [j.transform() for j in self.fixed_joints]

    def moving(self, names: Sequence[str],
               positions: Sequence[float]) -> Tuple[List[Transform], List[str]]:
        """The transforms of the moving joints at the given positions, and the moving joints
        of the tree that `names` lacks. Names that are not joints of the tree are ignored.

        Raises ValueError when names and positions differ in length or a position is not
        finite: such a message says nothing reliable about any joint.
        """
        if len(names) != len(positions):
            raise ValueError(f'{len(names)} joint names but {len(positions)} positions')
        out = []
        seen = set()
        for name, q in zip(names, positions):
            joint = self.moving_joints.get(name)
            if joint is None:
                continue
            if not math.isfinite(q):
                raise ValueError(f'the position of {name} is {q}')
            seen.add(name)
            out.append(joint.transform(float(q)))
        missing = [n for n in self.moving_joints if n not in seen]
        return out, missing

    def chain(self, child: str) -> List[Joint]:
        """The joints from the root to frame `child`, root first."""
        by_child = {j.child: j for j in self.joints}
        path = []
        while child != self.root:
            if child not in by_child:
                raise ValueError(f'frame {child} is not in the tree')
            path.append(by_child[child])
            child = path[-1].parent
        return path[::-1]

    def pose(self, frame: str, positions: Dict[str, float]) -> Transform:
        """The pose of `frame` in the root frame for joint positions by name (missing: 0)."""
        joints = self.chain(frame)
        if not joints:
            return Transform(self.root, frame, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
        out = joints[0].transform(positions.get(joints[0].name, 0.0))
        for j in joints[1:]:
            out = compose(out, j.transform(positions.get(j.name, 0.0)))
        return out


class RateGate:
    """At most `frequency_hz` openings per second of (sim) time; 0: every time.

    Time that goes back (a simulator reset, a bag played again) opens the gate at once.
    """

    def __init__(self, frequency_hz: float = 0.0):
        self.period = 1.0 / frequency_hz if frequency_hz > 0.0 else 0.0
        self.last: Optional[float] = None

    def due(self, t: float) -> bool:
        if self.last is None or self.period == 0.0 or t < self.last \
                or t >= self.last + self.period - 1e-9:
            self.last = t
            return True
        return False
