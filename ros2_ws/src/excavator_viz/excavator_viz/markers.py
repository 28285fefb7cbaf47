"""visualization_msgs markers of what the autonomy sees and does (no rclpy).

Everything is drawn in `base_link` from the autonomy's own outputs, never the simulator's truth:

* `truck`: the perceived truck, one CUBE or CYLINDER per geom of the one truck model (the scene
  MJCF's body `truck`, through excavator_perception.truck_model), posed by /truck/pose;
* `bed`: the inside of the bed at the walls' top, a LINE_STRIP;
* `goal`: the dump goal from /truck/load_goal: a SPHERE at the bucket pivot and an ARROW along
  the bucket's pitch q (about the turret's side axis, q = 0: along the boom's reach);
* `planned_path`: the newest plan's pivot path (control/task_trajectory), a LINE_STRIP;
* `executed_path`: the pivot measured by forward kinematics since that plan started.
"""
import math
from typing import Iterable, List, Sequence, Tuple

from geometry_msgs.msg import Point, Pose, Quaternion, Vector3
import numpy as np
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker

TRUCK_RGBA = (0.95, 0.65, 0.15, 0.6)
BED_RGBA = (1.0, 0.9, 0.2, 1.0)
GOAL_RGBA = (0.1, 0.8, 0.2, 1.0)
PLANNED_RGBA = (0.2, 0.5, 1.0, 1.0)
EXECUTED_RGBA = (1.0, 0.25, 0.25, 1.0)
BOX, CYLINDER = 6, 5  # mujoco.mjtGeom values


def yaw_of(q: Quaternion) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _quat_of_matrix(r: np.ndarray) -> Quaternion:
    w = math.sqrt(max(0.0, 1.0 + r[0, 0] + r[1, 1] + r[2, 2])) / 2.0
    x = math.copysign(math.sqrt(max(0.0, 1.0 + r[0, 0] - r[1, 1] - r[2, 2])) / 2.0,
                      r[2, 1] - r[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1.0 - r[0, 0] + r[1, 1] - r[2, 2])) / 2.0,
                      r[0, 2] - r[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1.0 - r[0, 0] - r[1, 1] + r[2, 2])) / 2.0,
                      r[1, 0] - r[0, 1])
    return Quaternion(x=x, y=y, z=z, w=w)


def _rot_z(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _marker(ns: str, mid: int, kind: int, frame: str, stamp, rgba) -> Marker:
    m = Marker(ns=ns, id=mid, type=kind, action=Marker.ADD)
    m.header.frame_id = frame
    m.header.stamp = stamp
    m.color = ColorRGBA(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])
    m.pose.orientation.w = 1.0
    return m


def truck_markers(geoms: Iterable, truck_xy_yaw: Sequence[float], frame: str,
                  stamp) -> List[Marker]:
    """One marker per truck geom (truck_model.Geom: kind, size, pos, rot in the truck frame)."""
    x, y, yaw = truck_xy_yaw
    rz = _rot_z(yaw)
    out = []
    for i, g in enumerate(geoms):
        kind = Marker.CUBE if g.kind == BOX else Marker.CYLINDER
        m = _marker('truck', i, kind, frame, stamp, TRUCK_RGBA)
        p = rz @ np.asarray(g.pos) + [x, y, 0.0]
        m.pose = Pose(position=Point(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                      orientation=_quat_of_matrix(rz @ np.asarray(g.rot)))
        if g.kind == BOX:
            m.scale = Vector3(x=2.0 * g.size[0], y=2.0 * g.size[1], z=2.0 * g.size[2])
        else:
            m.scale = Vector3(x=2.0 * g.size[0], y=2.0 * g.size[0], z=2.0 * g.size[1])
        out.append(m)
    return out


def bed_marker(bed_inside: np.ndarray, height: float, truck_xy_yaw: Sequence[float],
               frame: str, stamp) -> Marker:
    """The bed's inside ((x lo, x hi), (y lo, y hi)) in the truck frame, at `height` [m]."""
    x, y, yaw = truck_xy_yaw
    (x0, x1), (y0, y1) = bed_inside
    corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]])
    rz = _rot_z(yaw)[:2, :2]
    pts = corners @ rz.T + [x, y]
    m = _marker('bed', 0, Marker.LINE_STRIP, frame, stamp, BED_RGBA)
    m.scale.x = 0.05
    m.points = [Point(x=float(px), y=float(py), z=float(height)) for px, py in pts]
    return m


def goal_markers(goal: Sequence[float], frame: str, stamp,
                 arrow_length: float = 1.0) -> List[Marker]:
    """The dump goal (x, y, z [m], q [rad]): a sphere at the pivot, an arrow along the pitch."""
    x, y, z, q = (float(v) for v in goal)
    sphere = _marker('goal', 0, Marker.SPHERE, frame, stamp, GOAL_RGBA)
    sphere.pose.position = Point(x=x, y=y, z=z)
    sphere.scale = Vector3(x=0.3, y=0.3, z=0.3)
    swing = math.atan2(y, x)
    # Pitch about the turret's side axis: the direction (cos q, 0, -sin q) in the turret frame.
    d = np.array([math.cos(q) * math.cos(swing), math.cos(q) * math.sin(swing), -math.sin(q)])
    arrow = _marker('goal', 1, Marker.ARROW, frame, stamp, GOAL_RGBA)
    arrow.points = [Point(x=x, y=y, z=z), Point(x=x + arrow_length * float(d[0]),
                                                y=y + arrow_length * float(d[1]),
                                                z=z + arrow_length * float(d[2]))]
    arrow.scale = Vector3(x=0.08, y=0.16, z=0.2)
    return [sphere, arrow]


def path_marker(ns: str, xyz: np.ndarray, rgba: Tuple[float, float, float, float], frame: str,
                stamp, width: float = 0.04) -> Marker:
    """A LINE_STRIP through (N, 3) points [m]."""
    m = _marker(ns, 0, Marker.LINE_STRIP, frame, stamp, rgba)
    m.scale.x = width
    m.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in np.asarray(xyz)]
    return m


def plan_positions(positions: Sequence[float], dims: Sequence[str]) -> np.ndarray:
    """A TaskTrajectory's flat positions as (N, 3) x, y, z [m]."""
    n = len(dims)
    if n == 0 or len(positions) % n:
        raise ValueError(f'{len(positions)} positions do not fill rows of {n} dims')
    names = list(dims)
    missing = [d for d in ('x', 'y', 'z') if d not in names]
    if missing:
        raise ValueError(f'the plan lacks dims {missing}')
    rows = np.asarray(positions, dtype=float).reshape(-1, n)
    return rows[:, [names.index('x'), names.index('y'), names.index('z')]]


class ExecutedPath:
    """The measured pivot since the newest plan started, thinned to `min_step` [m]."""

    def __init__(self, min_step: float = 0.02, max_points: int = 5000):
        self.min_step = min_step
        self.max_points = max_points
        self.points: List[np.ndarray] = []
        self.since = math.inf

    def restart(self, t_start: float) -> None:
        self.points = []
        self.since = t_start

    def add(self, t: float, xyz: np.ndarray) -> bool:
        """Add a sample at sim time t [s]; True if it was kept."""
        if t < self.since or len(self.points) >= self.max_points:
            return False
        if self.points and np.linalg.norm(xyz - self.points[-1]) < self.min_step:
            return False
        self.points.append(np.asarray(xyz, dtype=float))
        return True
