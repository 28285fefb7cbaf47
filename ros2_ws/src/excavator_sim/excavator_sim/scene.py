"""The simulated site: machine, truck and granular payload on MuJoCo (no rclpy).

The scene owns one MjModel/MjData. It applies effort commands with the machine's limits, holds
the joints with brakes when commands stop, enforces the hydraulic flow (speed) limits, moves the
truck, and counts where the payload's particles are. The ROS node is a thin layer over it.

Speed (bench/bench_sim.py): the payload's contacts cost most of a step. Two solver options that
do not change the model are set at load time (Scene._tune), and a site at rest under the brakes
sleeps: it stops stepping until something can move it (SceneConfig.sleep_tolerance).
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
    # Sleep: braked, and every dof slower than sleep_tolerance (rad/s times the dof's length
    # scale for the joints, as MuJoCo's own sleep_tolerance) for sleep_window, the whole site
    # sleeps: its velocities read 0 and the steps only advance the time until a command, a
    # truck move, a reset or a write to the state wakes it, as it fell asleep. 0: never.
    sleep_tolerance: float = 0.01    # [m/s]
    sleep_window: float = 0.1        # [s] of sim time
    scene_file: Optional[str] = None  # default: excavator_description's scene.xml
    extra: Dict[str, float] = field(default_factory=dict)

    def validate(self) -> None:
        if self.n_particles < 0 or self.n_particles > 400:
            raise ValueError(f'n_particles must be in [0, 400], got {self.n_particles}')
        for name in ('particle_radius', 'particle_mass', 'command_timeout', 'arena_radius',
                     'sleep_window'):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0.0:
                raise ValueError(f'{name} must be a positive finite number, got {value}')
        if not math.isfinite(self.sleep_tolerance) or self.sleep_tolerance < 0.0:
            raise ValueError('sleep_tolerance must be a finite speed >= 0 [m/s] (0: never '
                             f'sleep), got {self.sleep_tolerance}')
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


# A write to any of these wakes a sleeping site: positions, velocities, applied forces, the
# truck's pose.
_WATCHED_STATE = (mujoco.mjtState.mjSTATE_QPOS | mujoco.mjtState.mjSTATE_QVEL
                  | mujoco.mjtState.mjSTATE_MOCAP_POS | mujoco.mjtState.mjSTATE_MOCAP_QUAT
                  | mujoco.mjtState.mjSTATE_QFRC_APPLIED | mujoco.mjtState.mjSTATE_XFRC_APPLIED)


def _as_slice(index: np.ndarray):
    """Return a slice for consecutive indices (a view when indexing), else the indices."""
    first = int(index[0])
    if np.array_equal(index, np.arange(first, first + len(index))):
        return slice(first, first + len(index))
    return index


class Scene:
    """The MuJoCo site. Not thread-safe: the caller serialises access."""

    def __init__(self, config: Optional[SceneConfig] = None):
        self.config = config or SceneConfig()
        self.config.validate()
        path = self.config.scene_file or str(scene_path())
        spec = mujoco.MjSpec.from_file(path)
        self._add_particles(spec)
        self._tune(spec)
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
        # The joints' addresses as slices where they are adjacent (as here): cheaper to index.
        self._joint_qpos, self._joint_dofs = _as_slice(self.qadr), _as_slice(self.dadr)
        self._vel_low = -self.velocity_limit
        self._effort_low = -self.effort_limit
        # Sleep (SceneConfig.sleep_tolerance): steps at rest so far, and what a wake looks for.
        self._sleep_steps = (int(math.ceil(self.config.sleep_window / m.opt.timestep - 1e-9))
                             if self.config.sleep_tolerance > 0.0 else 0)
        self._calm_steps = 0
        self._speed = np.zeros(m.nv)
        self._dof_length = m.dof_length.copy()
        self._state_now = np.zeros(mujoco.mj_stateSize(m, _WATCHED_STATE))
        self._state_slept = b''
        self._qvel_slept = np.zeros(m.nv)
        self.asleep = False
        self._command = np.zeros(4)
        self._command_time = -math.inf
        self.braked = True
        self.reset()

    # --- construction ---------------------------------------------------------------------------
    @staticmethod
    def _tune(spec) -> None:
        """Set solver options that change the cost of a step but not the model.

        Measured by instruction counts of mj_step (valgrind callgrind, 600 steps with 100
        particles; bench/bench_sim.py's wall-clock figures agree but are noisy here):
        - no midphase (bounding-volume trees over the geoms of a body pair): the bucket's 5
          boxes and the truck's 12 geoms are few, and testing each against a sphere's bounding
          sphere costs less than walking the trees. The contacts are the same and the
          trajectories bitwise identical. 14 % fewer instructions a step with the bucket full
          and swinging, 12 % at rest, 25 % with the load in the bed.
        - no islands: the payload in the bucket and the machine are one island, and a load in
          the bed is 100 islands of one sphere each; one solve for all costs less than finding
          the islands and solving them one by one (a further 9 % swinging, 19 % with the load
          in the bed). The same equations to the same tolerance; the trajectories differ by
          rounding, so grain by grain, not in what a dump delivers or how fast.
        The scene file's solver (CG, iterations, tolerance, pyramidal cones) is kept: elliptic
        cones cost 12 % less again but hold the load longer in a dump (in a replayed operator
        load, 17 of 100 particles still in the bucket when pyramidal cones had emptied it).
        """
        spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_MIDPHASE)
        spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_ISLAND)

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
        return (d.qpos[self._joint_qpos].copy(), d.qvel[self._joint_dofs].copy(),
                d.qfrc_actuator[self._joint_dofs].copy())

    def reset(self) -> None:
        """Put the machine, the payload and the truck back in their starting state."""
        m, d, cfg = self.model, self.data, self.config
        self.wake()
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
        if not np.isfinite(tau).all():
            raise ValueError(f'efforts must be finite, got {tau.tolist()}')
        # np.minimum(np.maximum()) is np.clip at a third of its cost on 4 values.
        self._command = np.minimum(np.maximum(tau, self._effort_low), self.effort_limit)
        self._command_time = self.data.time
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
        self.wake()

    def step(self, n: int = 1) -> None:
        """Advance the physics by n fixed steps.

        While the site sleeps (SceneConfig.sleep_tolerance) a step only advances the time.
        A command, set_truck_pose, reset and apply_state_vector wake it, and so does a write to
        the data's qpos, qvel, qfrc_applied, xfrc_applied or mocap poses; other writes (to the
        model, say) need a wake() first.
        """
        d, m = self.data, self.model
        dt = m.opt.timestep
        timeout = self.config.command_timeout
        joints = self._joint_dofs
        checked = False  # nothing else writes to the data between the steps of one call
        for _ in range(n):
            stale = d.time - self._command_time > timeout
            if stale:
                if not self.braked:
                    self._engage_brakes()
            else:
                if self.braked:
                    self._release_brakes()
                d.ctrl[:] = self._command
            if self.asleep:
                if checked or self._untouched():
                    checked = True
                    d.time += dt
                    continue
                self.asleep = False  # written to: go on from what was written
                self._calm_steps = 0
            mujoco.mj_step(m, d)
            # Hydraulic flow limit: a cylinder cannot move faster than its pump delivers.
            qd = d.qvel[joints]
            np.maximum(qd, self._vel_low, out=qd)
            np.minimum(qd, self.velocity_limit, out=qd)
            if joints is self.dadr:  # indices, not a slice: qd is a copy
                d.qvel[joints] = qd
            if self.braked and self._sleep_steps:
                checked = self._watch_rest()

    # --- sleep ----------------------------------------------------------------------------------
    def _watch_rest(self) -> bool:
        """Count the steps at rest under the brakes; fall asleep after sleep_window of them.

        Returns whether the site fell asleep now. The whole site sleeps or none of it, and it
        keeps its velocities for the wake (see wake()). MuJoCo's own island sleep
        (mjENBL_SLEEP) does not fit here: the actuated machine never sleeps, nor the payload in
        its bucket (one island with it); allowed to, a machine woken under its payload (with
        the velocities zeroed, as MuJoCo does) set the pile jittering at 0.1 to 0.5 m/s for
        seconds; and a load in the bed touches the truck, a mocap body, which wakes what it
        touches. At rest the soft contacts creep (the pile in a braked bucket settles by about
        6 cm in 10 s); asleep, it holds still.
        """
        d = self.data
        speed = self._speed
        np.abs(d.qvel, out=speed)
        speed *= self._dof_length  # rad/s -> m/s for the joints; 1 for the slide joints
        if speed.max() >= self.config.sleep_tolerance:
            self._calm_steps = 0
            return False
        self._calm_steps += 1
        if self._calm_steps < self._sleep_steps:
            return False
        self._qvel_slept[:] = d.qvel
        d.qvel[:] = 0.0
        mujoco.mj_forward(self.model, d)  # accelerations and forces of the resting site
        mujoco.mj_getState(self.model, d, self._state_now, _WATCHED_STATE)
        self._state_slept = self._state_now.tobytes()
        self.asleep = True
        return True

    def _untouched(self) -> bool:
        """Whether the watched state is bit for bit as it fell asleep (nobody wrote to it)."""
        mujoco.mj_getState(self.model, self.data, self._state_now, _WATCHED_STATE)
        return self._state_now.tobytes() == self._state_slept

    def wake(self) -> None:
        """End the sleep (if any): the next step is a physics step again.

        Unless the state was written to meanwhile, the site wakes as it fell asleep, its
        velocities (all below sleep_tolerance) included: a sleep only delays the physics.
        """
        if self.asleep and self._untouched():
            self.data.qvel[:] = self._qvel_slept
        self.asleep = False
        self._calm_steps = 0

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
        self.wake()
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
        self.wake()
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
