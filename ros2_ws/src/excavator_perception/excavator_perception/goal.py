"""The dump goal over the perceived truck (no rclpy).

The goal is the task-space point of GRAPH.md: the bucket pivot x, y, z [m] in base_link and the
bucket's pitch q [rad]. At the goal the bucket has its dumping pitch `q_dump`, the centre of its
cavity is over the bed's centre, its lowest point is `clearance` above the top of the bed's
walls (and `top_clearance` above the truck's highest point, the cab's roof, which it passes on
its way in) at every pitch from `q_carry` (the bucket comes in curled) to `q_dump` (it opens
over the bed, and hangs deepest on the way), and its mouth (the opening the load leaves by) is
over the inside of the bed, `bed_margin` in from the walls; the rest of the bucket may reach
out over a wall, above it.
The bucket's shape comes from the description model (its geoms in the bucket frame), the bed's
from the scene model, and the reach from the kinematics core (ExcavatorKinematics.ik, the same
IK the controller uses), so that the goal is one the arm can reach inside its limits.

When the preferred goal is out of reach, goals nearby are tried, in order of how far they are
from it: the cavity's centre moved along the line from the swing axis, by up to `max_shift`
(always keeping the mouth over the inside of the bed), and the clearance lowered to
`min_clearance` or raised by up to `max_raise`. If none is reachable there is no goal, and the
reason says why.
"""
from dataclasses import dataclass
import math
from typing import List, Optional, Sequence, Tuple

from excavator_description.kinematics import ExcavatorKinematics, PAYLOAD_POINT
import mujoco
import numpy as np

from .machine import MachineModel
from .truck_model import TruckModel


@dataclass
class GoalConfig:
    """Where to dump. Units: m, rad."""

    q_dump: float = 0.6               # [rad] bucket pitch at the goal (carry ~pi; at 0.8 the last
    # of the load slides out for 1.8 s, at 0.6 it falls out)
    q_carry: float = 2.95             # [rad] pitch the bucket comes over the truck with; it opens
    # from there to q_dump over the bed, so the clearance holds for every pitch in between
    clearance: float = 0.3            # [m] bucket's lowest point over the walls' top
    top_clearance: float = 0.15       # [m] ... and over the truck's highest point (the cab's
    # roof), which the bucket passes on its way in and out
    min_clearance: float = 0.2        # [m] least clearance tried when out of reach
    max_raise: float = 1.0            # [m] most extra clearance tried when out of reach
    max_shift: float = 1.0            # [m] most the cavity centre may move off the bed centre
    step: float = 0.25                # [m] search step of shifts and clearances
    bed_margin: float = 0.1           # [m] the bucket's mouth stays this far inside the walls
    comfort_radius: float = 5.0       # [m] a pivot nearer the swing axis than this costs twice
    # the shortfall: at the carry height the boom is then near its raise limit, and a motion
    # learned on a farther truck cuts inside its reach on the way


@dataclass
class DumpGoal:
    goal: np.ndarray                  # x, y, z [m] of the bucket pivot in base_link, q [rad]
    side: str                         # 'left' (truck at y > 0) or 'right'
    clearance: float                  # [m] of the bucket's lowest point over the walls
    shift: float                      # [m] of the cavity centre from the bed centre
    joints: np.ndarray                # IK solution [rad]
    reason: str


def side_of(y: float) -> str:
    """'left' if the truck's y in base_link is > 0, else 'right'."""
    return 'left' if y > 0.0 else 'right'


def _corners(half: np.ndarray, pos: np.ndarray, rot: np.ndarray) -> np.ndarray:
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    return pos + (signs * half) @ rot.T


class GoalPlanner:
    """Dump goals over a truck at (x, y, yaw) with its walls' top at a height."""

    def __init__(self, config: Optional[GoalConfig] = None,
                 kinematics: Optional[ExcavatorKinematics] = None,
                 machine: Optional[MachineModel] = None, truck: Optional[TruckModel] = None):
        self.cfg = config or GoalConfig()
        self.kin = kinematics or ExcavatorKinematics()
        machine = machine or MachineModel()
        self.truck = truck or TruckModel()
        corners = []
        for kind, size, pos, rot in machine.body_geoms_local('bucket'):
            if kind != mujoco.mjtGeom.mjGEOM_BOX:
                r = float(np.max(size[:3]))
                corners.append(_corners(np.full(3, r), pos, rot))
            else:
                corners.append(_corners(size[:3], pos, rot))
        if not corners:
            raise ValueError("the model's bucket has no geoms")
        self.bucket_corners = np.concatenate(corners)  # bucket frame [m]
        self.cavity = np.asarray(PAYLOAD_POINT, dtype=float)
        self.mouth = self._mouth(machine) if len(corners) else self.bucket_corners

    @staticmethod
    def _mouth(machine: MachineModel) -> np.ndarray:
        """Corners (4, 3) of the bucket's mouth in the bucket frame, from its plates: between
        the rear plate and the lip (the plates thin in x), between the side plates (thin in
        y), at the plates' open edge. Falls back to every corner of the bucket."""
        boxes = [(size[:3], pos) for kind, size, pos, rot in machine.body_geoms_local('bucket')
                 if kind == mujoco.mjtGeom.mjGEOM_BOX and np.allclose(rot, np.eye(3))]
        thin_x = sorted((b for b in boxes if np.argmin(b[0]) == 0), key=lambda b: b[1][0])
        thin_y = sorted((b for b in boxes if np.argmin(b[0]) == 1), key=lambda b: b[1][1])
        if len(thin_x) < 2 or len(thin_y) < 2:
            corners = [_corners(h, p, np.eye(3)) for h, p in boxes]
            return np.concatenate(corners)
        x0 = thin_x[0][1][0] + thin_x[0][0][0]
        x1 = thin_x[-1][1][0] - thin_x[-1][0][0]
        y0 = thin_y[0][1][1] + thin_y[0][0][1]
        y1 = thin_y[-1][1][1] - thin_y[-1][0][1]
        z = min(p[2] - h[2] for h, p in thin_x + thin_y)
        return np.array([[x, y, z] for x in (x0, x1) for y in (y0, y1)])

    @staticmethod
    def _pitched(points: np.ndarray, q: float) -> np.ndarray:
        """(radial, lateral, vertical) offsets [m] from the pivot of bucket-frame points."""
        c, s = math.cos(q), math.sin(q)
        return np.column_stack([c * points[:, 0] + s * points[:, 2], points[:, 1],
                                -s * points[:, 0] + c * points[:, 2]])

    def bucket_at(self, q: float) -> Tuple[np.ndarray, float, float]:
        """At pitch q: the mouth corners' (radial, lateral, vertical) offsets from the pivot
        [m], the hang of the bucket's lowest point below the pivot [m], and the cavity centre's
        radial offset [m]."""
        hang = float(-self._pitched(self.bucket_corners, q)[:, 2].min())
        cav = math.cos(q) * self.cavity[0] + math.sin(q) * self.cavity[2]
        return self._pitched(self.mouth, q), hang, float(cav)

    def hang_between(self, q0: float, q1: float, samples: int = 33) -> float:
        """The most the bucket hangs below its pivot [m] at any pitch between q0 and q1 [rad]
        (opening from the carry pitch to the dump pitch it hangs deepest near 2.1 rad: 1.8 m,
        against 1.1 m at 0.8 rad)."""
        lo, hi = sorted((q0, q1))
        return max(self.bucket_at(q)[1] for q in np.linspace(lo, hi, samples))

    def plan(self, x: float, y: float, yaw: float, wall_top: float,
             q_seed: Optional[Sequence[float]] = None,
             top: Optional[float] = None) -> Tuple[Optional[DumpGoal], str]:
        """The dump goal over a truck at x, y [m], yaw [rad] whose walls' top is at wall_top [m]
        and whose highest point (the cab's roof) is at top [m] (default: the truck model's, as
        high over the walls as in the model).

        Returns (goal, reason) or (None, reason) when no goal within the search is reachable.
        """
        cfg = self.cfg
        if not all(map(math.isfinite, (x, y, yaw, wall_top))):
            return None, f'the truck pose is not finite: x {x}, y {y}, yaw {yaw}, top {wall_top}'
        centre = np.array([x, y])
        dist = float(np.linalg.norm(centre))
        if dist < 1e-6:
            return None, 'the truck is on the swing axis'
        u = centre / dist
        off, _, cav = self.bucket_at(cfg.q_dump)
        hang = self.hang_between(cfg.q_dump, cfg.q_carry)
        shifts = [0.0]
        k = 1
        while k * cfg.step <= cfg.max_shift + 1e-9:
            shifts += [k * cfg.step, -k * cfg.step]
            k += 1
        clearances = [cfg.clearance]
        k = 1
        while True:
            lower = cfg.clearance - k * cfg.step
            higher = cfg.clearance + k * cfg.step
            added = False
            if lower >= cfg.min_clearance - 1e-9:
                clearances.append(lower)
                added = True
            if k * cfg.step <= cfg.max_raise + 1e-9:
                clearances.append(higher)
                added = True
            if not added:
                break
            k += 1
        # Cost: a shift of the cavity costs its length; a lower clearance twice its drop (the
        # walls matter more than where in the bed the load lands); a higher one its rise; a
        # pivot inside comfort_radius twice the shortfall.

        def cost(s: float, c: float) -> float:
            pivot_r = dist + s - cav
            return (abs(s) + 2.0 * max(0.0, cfg.clearance - c) + max(0.0, c - cfg.clearance)
                    + 2.0 * max(0.0, cfg.comfort_radius - pivot_r))
        candidates: List[Tuple[float, float, float]] = sorted(
            ((cost(s, c), s, c) for s in shifts for c in clearances),
            key=lambda t: (t[0], abs(t[1]), -t[2]))
        roof = top if top is not None else wall_top + (self.truck.top - self.truck.wall_top)
        cy, sy = math.cos(yaw), math.sin(yaw)
        inside = self.truck.bed_inside
        seed = self.kin.nominal if q_seed is None else np.asarray(q_seed, dtype=float)
        last = 'no candidate inside the bed'
        for _, shift, clearance in candidates:
            cav_xy = centre + shift * u
            r_cav = float(np.linalg.norm(cav_xy))
            if r_cav - cav < 0.5:
                continue
            ur = cav_xy / r_cav
            pivot = cav_xy - cav * ur
            ul = np.array([-ur[1], ur[0]])
            foot = pivot + off[:, :1] * ur + off[:, 1:2] * ul   # the mouth, horizontally
            d = foot - centre
            lx, ly = cy * d[:, 0] + sy * d[:, 1], -sy * d[:, 0] + cy * d[:, 1]
            m = cfg.bed_margin
            if (lx.min() < inside[0, 0] + m or lx.max() > inside[0, 1] - m
                    or ly.min() < inside[1, 0] + m or ly.max() > inside[1, 1] - m):
                last = (f"the bucket's mouth would not be over the bed {m:.2f} m in from the "
                        f'walls with its cavity {shift:+.2f} m off the centre')
                continue
            z = max(wall_top + hang + clearance, roof + hang + cfg.top_clearance)
            goal = np.array([pivot[0], pivot[1], z, cfg.q_dump])
            res = self.kin.ik(goal, seed)
            if res.success:
                return DumpGoal(goal, side_of(y), clearance, shift, res.q,
                                f'cavity {shift:+.2f} m off the bed centre, bucket '
                                f'{clearance:.2f} m over the walls'), 'ok'
            last = res.reason
        return None, (f'no reachable dump goal over the truck at {dist:.2f} m from the swing '
                      f"axis (walls' top {wall_top:.2f} m, q {cfg.q_dump:.2f} rad, clearance "
                      f'{cfg.min_clearance:.2f} to {cfg.clearance + cfg.max_raise:.2f} m, '
                      f'cavity up to {cfg.max_shift:.2f} m off centre); last: {last}')
