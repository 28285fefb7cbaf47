"""The simulated site: machine, truck and granular payload on MuJoCo (no rclpy).

The scene owns one MjModel/MjData. It applies effort commands with the machine's limits, holds
the joints with brakes when commands stop, enforces the hydraulic flow (speed) limits, moves the
truck, and counts where the payload's particles are. The ROS node is a thin layer over it.
"""
from dataclasses import dataclass, field
import math
from typing import Dict, Optional, Sequence, Tuple
import xml.etree.ElementTree as ET

from excavator_description.paths import scene_path
import mujoco
import numpy as np

JOINT_NAMES = ('swing_joint', 'boom_joint', 'stick_joint', 'bucket_joint')
BRAKE_NAMES = ('brake_swing', 'brake_boom', 'brake_stick', 'brake_bucket')

# The bucket cavity in the bucket frame [m] (see excavator.xml): x from the rear plate to the lip,
# y between the side plates, z from the mouth (the pivot-tip chord) to the shell.
BUCKET_CAVITY = ((0.12, 1.49), (-0.56, 0.56), (0.0, 0.80))
# The truck bed's inside in the truck frame [m] (see scene.xml): floor top 1.45 m, walls 2.5 m.
BED_INSIDE = ((-2.60, 2.60), (-1.15, 1.15), (1.45, 2.50))
# The machine's footprint around the swing axis [m]: a truck may not be placed over it.
MACHINE_KEEP_OUT = ((-2.9, 2.9), (-1.75, 1.75))
# The truck's footprint in its own frame [m], chassis and cab included.
TRUCK_FOOTPRINT = ((-2.65, 4.05), (-1.2, 1.2))


@dataclass
class SceneConfig:
    """Parameters of the simulated site. Units: m, kg, s, rad."""

    n_particles: int = 100           # granular payload bodies (at least 100 for issue scale)
    particle_radius: float = 0.085   # [m]
    particle_mass: float = 16.0      # [kg] 100 x 16 kg: 1.6 t, a 1 m^3 bucket of soil
    particle_friction: float = 0.9   # sliding friction coefficient, soil on steel
    command_timeout: float = 0.2     # [s] of sim time without a command before the brakes hold
    start_joints: Tuple[float, float, float, float] = (0.0, -0.60, 1.50, 2.20)  # [rad]
    truck_pose: Tuple[float, float, float] = (1.0, 6.0, 0.0)  # x [m], y [m], yaw [rad]
    arena_radius: float = 20.0       # [m] the truck's origin must stay within it
    settle_time: float = 0.4         # [s] the payload settles in the bucket before t = 0
    fill: bool = True                # start with a full bucket
    scene_file: Optional[str] = None  # default: excavator_description's scene.xml
    extra: Dict[str, float] = field(default_factory=dict)

    def validate(self) -> None:
        if self.n_particles < 0 or self.n_particles > 400:
            raise ValueError(f'n_particles must be in [0, 400], got {self.n_particles}')
        for name in ('particle_radius', 'particle_mass', 'command_timeout', 'arena_radius'):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0.0:
                raise ValueError(f'{name} must be a positive finite number, got {value}')
        if len(self.start_joints) != 4 or not all(map(math.isfinite, self.start_joints)):
            raise ValueError('start_joints must be 4 finite joint angles [rad]')


def yaw_to_quat(yaw: float) -> np.ndarray:
    """Return the (w, x, y, z) quaternion of a rotation by yaw [rad] about z."""
    return np.array([math.cos(yaw / 2.0), 0.0, 0.0, math.sin(yaw / 2.0)])


def quat_to_yaw(q: Sequence[float]) -> float:
    """Return the yaw [rad] of a (w, x, y, z) quaternion."""
    w, x, y, z = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _rect_corners(x_range, y_range, x, y, yaw) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    pts = np.array([[px, py] for px in x_range for py in y_range])
    rot = np.array([[c, -s], [s, c]])
    return pts @ rot.T + np.array([x, y])


def _rects_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Separating-axis test for two convex quadrilaterals given by their corners."""
    for poly in (a, b):
        hull = poly[[0, 1, 3, 2]]
        for i in range(4):
            edge = hull[(i + 1) % 4] - hull[i]
            axis = np.array([-edge[1], edge[0]])
            pa, pb = a @ axis, b @ axis
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


def read_velocity_limits(mjcf_file: str) -> np.ndarray:
    """Read the joint speed limits [rad/s] from the machine model's custom numerics."""
    tree = ET.parse(mjcf_file)
    limits = {}
    for node in tree.iter('numeric'):
        name = node.get('name', '')
        if name.startswith('velocity_limit:'):
            limits[name.split(':', 1)[1]] = float(node.get('data'))
    missing = [j for j in JOINT_NAMES if j not in limits]
    if missing:
        raise ValueError(f'{mjcf_file} has no velocity_limit for {missing}')
    return np.array([limits[j] for j in JOINT_NAMES])


class Scene:
    """The MuJoCo site. Not thread-safe: the caller serialises access."""

    def __init__(self, config: Optional[SceneConfig] = None):
        self.config = config or SceneConfig()
        self.config.validate()
        path = self.config.scene_file or str(scene_path())
        spec = mujoco.MjSpec.from_file(path)
        self._add_particles(spec)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.qadr = np.array([m.joint(j).qposadr[0] for j in JOINT_NAMES])
        self.dadr = np.array([m.joint(j).dofadr[0] for j in JOINT_NAMES])
        self.brake_ids = np.array([m.equality(b).id for b in BRAKE_NAMES])
        self.lower = np.array([m.joint(j).range[0] if m.joint(j).limited else -np.inf
                               for j in JOINT_NAMES])
        self.upper = np.array([m.joint(j).range[1] if m.joint(j).limited else np.inf
                               for j in JOINT_NAMES])
        self.effort_limit = np.array([m.actuator_ctrlrange[i, 1] for i in range(4)])
        machine_file = str(scene_path().parent / 'excavator.xml') if not self.config.scene_file \
            else self.config.scene_file.replace('scene.xml', 'excavator.xml')
        self.velocity_limit = read_velocity_limits(machine_file)
        self.truck_mocap = m.body_mocapid[m.body('truck').id]
        truck_body = m.body('truck').id
        machine = {m.body(b).id for b in ('base_link', 'turret', 'boom', 'stick', 'bucket')}
        self.truck_geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] == truck_body]
        self.machine_geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] in machine]
        self.bucket_geoms = [g for g in self.machine_geoms
                             if m.geom_bodyid[g] == m.body('bucket').id]
        self.arm_geoms = [g for g in self.machine_geoms
                          if m.geom_bodyid[g] in (m.body('boom').id, m.body('stick').id)]
        self.bucket_body = m.body('bucket').id
        self.turret_body = m.body('turret').id
        self.particle_qadr = np.array(
            [m.joint(f'particle_{i}_x').qposadr[0] for i in range(self.config.n_particles)],
            dtype=int)
        self.particle_dadr = np.array(
            [m.joint(f'particle_{i}_x').dofadr[0] for i in range(self.config.n_particles)],
            dtype=int)
        self._command = np.zeros(4)
        self._command_time = -math.inf
        self.braked = True
        self.reset()

    # --- construction ---------------------------------------------------------------------------
    def _add_particles(self, spec) -> None:
        """Add the granular payload: spheres on three slide joints each.

        Slide joints (no rotation) halve the degrees of freedom of free joints and keep the
        spheres from rolling like marbles, which is closer to soil; measured 3.8 ms -> 0.25 ms
        per step for 120 particles at rest in the bucket.
        """
        cfg = self.config
        for i in range(cfg.n_particles):
            body = spec.worldbody.add_body(name=f'particle_{i}')
            for axis, suffix in (((1, 0, 0), 'x'), ((0, 1, 0), 'y'), ((0, 0, 1), 'z')):
                body.add_joint(name=f'particle_{i}_{suffix}', type=mujoco.mjtJoint.mjJNT_SLIDE,
                               axis=axis, damping=1.0)
            body.add_geom(name=f'particle_{i}', type=mujoco.mjtGeom.mjGEOM_SPHERE,
                          size=[cfg.particle_radius, 0, 0], mass=cfg.particle_mass,
                          friction=[cfg.particle_friction, 0.005, 0.0001],
                          rgba=[0.42, 0.33, 0.22, 1.0])

    # --- state ----------------------------------------------------------------------------------
    @property
    def time(self) -> float:
        return float(self.data.time)

    def joint_state(self) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return joint positions [rad], velocities [rad/s] and applied efforts [N*m]."""
        d = self.data
        return (d.qpos[self.qadr].copy(), d.qvel[self.dadr].copy(),
                d.qfrc_actuator[self.dadr].copy())

    def reset(self) -> None:
        """Put the machine, the payload and the truck back in their starting state."""
        m, d, cfg = self.model, self.data, self.config
        mujoco.mj_resetData(m, d)
        d.qpos[self.qadr] = cfg.start_joints
        self._place_truck(*cfg.truck_pose)
        mujoco.mj_forward(m, d)
        self._fill_bucket()
        self._command[:] = 0.0
        self._command_time = -math.inf
        self._engage_brakes()
        steps = int(round(cfg.settle_time / m.opt.timestep)) if cfg.n_particles else 0
        for _ in range(steps):
            mujoco.mj_step(m, d)
        d.qvel[:] = 0.0
        d.time = 0.0
        mujoco.mj_forward(m, d)

    def _fill_bucket(self) -> None:
        """Place the particles on a grid inside the bucket cavity, or off to the side."""
        cfg = self.config
        if not cfg.n_particles:
            return
        d = self.data
        spacing = 2.05 * cfg.particle_radius
        (x0, x1), (y0, y1), (z0, z1) = BUCKET_CAVITY
        r = cfg.particle_radius * 1.05
        grid = [(x, y, z)
                for z in np.arange(z1 - r, z0 + r, -spacing)
                for x in np.arange(x0 + r, x1 - r, spacing)
                for y in np.arange(y0 + r, y1 - r + 1e-9, spacing)]
        rot = d.xmat[self.bucket_body].reshape(3, 3)
        pivot = d.xpos[self.bucket_body]
        for i, adr in enumerate(self.particle_qadr):
            if cfg.fill and i < len(grid):
                world = pivot + rot @ np.array(grid[i])
            else:  # more particles than fit, or an empty bucket: a heap on the ground behind
                world = np.array([-6.0 - spacing * (i % 10), spacing * (i // 10 % 10),
                                  cfg.particle_radius + spacing * (i // 100)])
            d.qpos[adr:adr + 3] = world

    # --- commands -------------------------------------------------------------------------------
    def set_command(self, efforts: Sequence[float]) -> np.ndarray:
        """Take joint efforts [N*m] in joint order; clip them to the model's limits.

        Raises ValueError (and applies nothing) on a wrong length or a non-finite value.
        Returns the efforts that will be applied.
        """
        tau = np.asarray(efforts, dtype=float)
        if tau.shape != (4,):
            raise ValueError(f'expected 4 efforts (one per joint: {", ".join(JOINT_NAMES)}), '
                             f'got {tau.size}')
        if not np.all(np.isfinite(tau)):
            raise ValueError(f'efforts must be finite, got {tau.tolist()}')
        self._command = np.clip(tau, -self.effort_limit, self.effort_limit)
        self._command_time = self.time
        return self._command.copy()

    def command_age(self) -> float:
        return self.time - self._command_time

    def _engage_brakes(self) -> None:
        d = self.data
        self.model.eq_data[self.brake_ids, 0] = d.qpos[self.qadr]
        d.eq_active[self.brake_ids] = 1
        d.ctrl[:] = 0.0
        self.braked = True

    def _release_brakes(self) -> None:
        self.data.eq_active[self.brake_ids] = 0
        self.braked = False

    def step(self, n: int = 1) -> None:
        """Advance the physics by n fixed steps."""
        d = self.data
        for _ in range(n):
            stale = self.command_age() > self.config.command_timeout
            if stale and not self.braked:
                self._engage_brakes()
            elif not stale:
                if self.braked:
                    self._release_brakes()
                d.ctrl[:] = self._command
            mujoco.mj_step(self.model, d)
            # Hydraulic flow limit: a cylinder cannot move faster than its pump delivers.
            qd = d.qvel[self.dadr]
            d.qvel[self.dadr] = np.clip(qd, -self.velocity_limit, self.velocity_limit)

    # --- truck ----------------------------------------------------------------------------------
    def check_truck_pose(self, x: float, y: float, yaw: float) -> Optional[str]:
        """Return why a truck pose is refused, or None if it is acceptable."""
        if not all(map(math.isfinite, (x, y, yaw))):
            return f'the truck pose must be finite, got x={x}, y={y}, yaw={yaw}'
        if math.hypot(x, y) > self.config.arena_radius:
            return (f'the truck at ({x:.2f}, {y:.2f}) m is {math.hypot(x, y):.2f} m from the '
                    f'machine, outside the {self.config.arena_radius:.1f} m arena')
        truck = _rect_corners(*TRUCK_FOOTPRINT, x, y, yaw)
        machine = _rect_corners(*MACHINE_KEEP_OUT, 0.0, 0.0, 0.0)
        if _rects_overlap(truck, machine):
            return (f'the truck at ({x:.2f}, {y:.2f}) m, yaw {math.degrees(yaw):.1f} deg would '
                    'overlap the machine; move it farther away')
        return None

    def set_truck_pose(self, x: float, y: float, yaw: float) -> None:
        """Move the truck (its frame on the ground, yaw only). Raises ValueError if refused."""
        reason = self.check_truck_pose(x, y, yaw)
        if reason:
            raise ValueError(reason)
        self._place_truck(x, y, yaw)
        mujoco.mj_forward(self.model, self.data)

    def _place_truck(self, x: float, y: float, yaw: float) -> None:
        self.data.mocap_pos[self.truck_mocap] = [x, y, 0.0]
        self.data.mocap_quat[self.truck_mocap] = yaw_to_quat(yaw)

    def truck_pose(self) -> Tuple[float, float, float]:
        """Return the truck's x [m], y [m] and yaw [rad] in the world (= base_link) frame."""
        pos = self.data.mocap_pos[self.truck_mocap]
        return float(pos[0]), float(pos[1]), quat_to_yaw(self.data.mocap_quat[self.truck_mocap])

    # --- payload --------------------------------------------------------------------------------
    def particle_positions(self) -> np.ndarray:
        """Return the particles' centres in the world frame, (N, 3) [m]."""
        q = self.data.qpos
        idx = self.particle_qadr[:, None] + np.arange(3)[None, :]
        return q[idx] if len(self.particle_qadr) else np.zeros((0, 3))

    def payload_status(self) -> Dict[str, int]:
        """Count the particles in the bucket, in the truck bed, spilled and in flight."""
        pts = self.particle_positions()
        d = self.data
        r = self.config.particle_radius
        rot = d.xmat[self.bucket_body].reshape(3, 3)
        local = (pts - d.xpos[self.bucket_body]) @ rot
        (bx0, bx1), (by0, by1), (bz0, bz1) = BUCKET_CAVITY
        in_bucket = ((local[:, 0] > bx0 - r) & (local[:, 0] < bx1 + r)
                     & (local[:, 1] > by0 - r) & (local[:, 1] < by1 + r)
                     & (local[:, 2] > bz0 - 2 * r) & (local[:, 2] < bz1 + r))
        tx, ty, tyaw = self.truck_pose()
        c, s = math.cos(tyaw), math.sin(tyaw)
        dx, dy = pts[:, 0] - tx, pts[:, 1] - ty
        lx, ly = c * dx + s * dy, -s * dx + c * dy
        (tx0, tx1), (ty0, ty1), (tz0, tz1) = BED_INSIDE
        in_truck = ((lx > tx0) & (lx < tx1) & (ly > ty0) & (ly < ty1)
                    & (pts[:, 2] > tz0) & (pts[:, 2] < tz1 + 1.0)) & ~in_bucket
        # Spilled: at rest outside the bucket and the bed, on the ground or on anything else.
        idx = self.particle_dadr[:, None] + np.arange(3)[None, :]
        speed = np.linalg.norm(d.qvel[idx], axis=1) if len(pts) else np.zeros(0)
        spilled = ((pts[:, 2] < 3.0 * r) | (speed < 0.05)) & ~in_truck & ~in_bucket
        total = len(pts)
        counts = {'total': total, 'in_bucket': int(in_bucket.sum()),
                  'in_truck': int(in_truck.sum()), 'spilled': int(spilled.sum())}
        counts['in_flight'] = total - counts['in_bucket'] - counts['in_truck'] - counts['spilled']
        return counts

    # --- state vector shared with the stereo process --------------------------------------------
    def state_vector(self) -> np.ndarray:
        """Return [time, qpos..., truck x, y, z, qw, qx, qy, qz]: what rendering needs."""
        d = self.data
        return np.concatenate(([d.time], d.qpos, d.mocap_pos[self.truck_mocap],
                               d.mocap_quat[self.truck_mocap]))

    def apply_state_vector(self, state: Sequence[float]) -> float:
        """Set the kinematic state from state_vector() output; return its time [s]."""
        state = np.asarray(state, dtype=float)
        nq = self.model.nq
        if state.shape != (1 + nq + 7,):
            raise ValueError(f'state vector has {state.size} values; this scene needs '
                             f'{1 + nq + 7} (n_particles differs between processes?)')
        d = self.data
        d.time = state[0]
        d.qpos[:] = state[1:1 + nq]
        d.mocap_pos[self.truck_mocap] = state[1 + nq:4 + nq]
        d.mocap_quat[self.truck_mocap] = state[4 + nq:8 + nq]
        mujoco.mj_kinematics(self.model, d)
        return float(state[0])

    def bucket_pivot(self) -> np.ndarray:
        """Return the bucket pivot (the task-space point) in the world frame [m]."""
        return self.data.xpos[self.bucket_body].copy()

    def clearance(self, distmax: float = 5.0) -> Dict[str, float]:
        """Least distances [m] from the bucket and from the arm to the truck, and the contacts.

        Distances beyond distmax are reported as distmax (mj_geomDistance's cut-off).
        """
        m, d = self.model, self.data

        def least(geoms) -> float:
            return min(mujoco.mj_geomDistance(m, d, a, b, distmax, None)
                       for a in geoms for b in self.truck_geoms)
        truck, machine = set(self.truck_geoms), set(self.machine_geoms)
        contacts = sum(1 for i in range(d.ncon)
                       if (d.contact[i].geom1 in truck and d.contact[i].geom2 in machine)
                       or (d.contact[i].geom2 in truck and d.contact[i].geom1 in machine))
        return {'bucket_truck': float(least(self.bucket_geoms)),
                'arm_truck': float(least(self.arm_geoms)), 'contacts': int(contacts)}
