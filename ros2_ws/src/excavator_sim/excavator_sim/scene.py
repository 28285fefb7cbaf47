"""The simulated site: machine, truck, granular payload and obstacles on MuJoCo (no rclpy).

The scene owns one MjModel/MjData. It applies effort commands with the machine's limits, holds
the joints with brakes when commands stop, enforces the hydraulic flow (speed) limits, moves the
truck (at once, or gliding over truck_move_time with its load), places upright cylinders as
obstacles (fixed or walking at a constant velocity), and counts where the payload's particles
are. The ROS node is a thin layer over it.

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

from .soil import SoilConfig
from .soil_sim import SoilSim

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
# Obstacles (/mujoco_sim/set_obstacles): the sizes and speeds a cylinder may have.
OBSTACLE_RADIUS = 3.0    # [m] radius in (0, OBSTACLE_RADIUS]
OBSTACLE_HEIGHT = 10.0   # [m] height in (0, OBSTACLE_HEIGHT]
OBSTACLE_SPEED = 5.0     # [m/s] ground speed at most
# A free slot: a small cylinder under the ground, with no contacts; lasers and cameras, above
# the ground, cannot see it.
_PARKED_Z = -50.0        # [m]
_PARKED_SIZE = 0.01      # [m]
# The render state's last value is _OBSTACLE_TAG + K, after K obstacle slots of 4 values each.
# A state vector from before the obstacles ends with the truck's quaternion, within [-1, 1].
_OBSTACLE_TAG = 1000.0
# With soil, the render state ends with the soil's block (SoilSim.render_block) and then
# _SOIL_TAG + the block's size; a state without soil ends as before (at most _OBSTACLE_TAG + 64).
_SOIL_TAG = 1.0e7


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
    max_obstacles: int = 8           # obstacle slots (mocap cylinders); set_obstacles fills them
    truck_move_time: float = 1.0     # [s] of sim time a move_truck glide takes; 0: at once
    # Sleep: braked, and every dof slower than sleep_tolerance (rad/s times the dof's length
    # scale for the joints, as MuJoCo's own sleep_tolerance) for sleep_window, the whole site
    # sleeps: its velocities read 0 and the steps only advance the time until a command, a
    # truck move, a reset or a write to the state wakes it, as it fell asleep. 0: never.
    sleep_tolerance: float = 0.01    # [m/s]
    sleep_window: float = 0.1        # [s] of sim time
    scene_file: Optional[str] = None  # default: excavator_description's scene.xml
    # A soil pile that the bucket digs, and a bed that keeps its load (soil_sim.py); None: none.
    soil: Optional[SoilConfig] = None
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
        if self.max_obstacles < 0 or self.max_obstacles > 64:
            raise ValueError(f'max_obstacles must be in [0, 64], got {self.max_obstacles}')
        if not math.isfinite(self.truck_move_time) or self.truck_move_time < 0.0:
            raise ValueError('truck_move_time must be a finite time >= 0 [s] (0: at once), got '
                             f'{self.truck_move_time}')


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


def _circle_meets_rect(cx: float, cy: float, r: float, x_range, y_range) -> bool:
    """Whether a disc (centre, radius) overlaps an axis-aligned rectangle (in its own frame)."""
    dx = cx - min(max(cx, x_range[0]), x_range[1])
    dy = cy - min(max(cy, y_range[0]), y_range[1])
    return dx * dx + dy * dy < r * r


def _geom_box_corners(model, data, geoms) -> np.ndarray:
    """The corners of the geoms' bounding boxes (geom_aabb, 8 a geom) in the world [m], (N, 3)."""
    signs = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)], float)
    out = [data.geom_xpos[g] + (model.geom_aabb[g, :3] + signs * model.geom_aabb[g, 3:])
           @ data.geom_xmat[g].reshape(3, 3).T for g in geoms]
    return np.vstack(out) if out else np.zeros((0, 3))


def smoothstep5(tau: float) -> Tuple[float, float, float]:
    """The quintic smoothstep s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 on [0, 1], and its first and
    second derivatives: from rest to rest, with no jump in acceleration at either end."""
    t = min(max(tau, 0.0), 1.0)
    return (t ** 3 * (10.0 - 15.0 * t + 6.0 * t * t), 30.0 * t * t * (1.0 - t) ** 2,
            60.0 * t * (1.0 - t) * (1.0 - 2.0 * t))


def _wrap(angle: float) -> float:
    return math.atan2(math.sin(angle), math.cos(angle))


def state_layout(state: Sequence[float]) -> Tuple[int, int]:
    """Return (n_particles, obstacle slots) of a Scene.state_vector, old or new.

    Layout: time, qpos (4 joints, then 3 a particle), the truck's position (3) and quaternion
    (4), then, since the obstacles, 4 values a slot (x, y, radius, height; radius 0: free) and
    _OBSTACLE_TAG + the number of slots. A vector from before holds no slots (0).
    """
    state, _ = split_soil(state)
    tagged = bool(state.size) and state[-1] >= _OBSTACLE_TAG
    slots = int(round(state[-1] - _OBSTACLE_TAG)) if tagged else 0
    rest = state.size - (4 * slots + 1 if tagged else 0)
    return (rest - 1 - 7 - 4) // 3, slots


def split_soil(state: Sequence[float]) -> Tuple[np.ndarray, Optional[np.ndarray]]:
    """Split a Scene.state_vector into the state without soil and the soil's block (None if it
    has none)."""
    state = np.asarray(state, dtype=float).reshape(-1)
    if state.size and state[-1] >= _SOIL_TAG:
        n = int(round(state[-1] - _SOIL_TAG))
        if n + 1 > state.size:
            raise ValueError(f'state vector says it ends with {n} soil values but holds only '
                             f'{state.size} values')
        return state[:-(n + 1)], state[-(n + 1):-1]
    return state, None


def scene_for_state(state: Sequence[float]) -> 'Scene':
    """A scene that can show a state vector of another process's scene: as many particles and
    obstacle slots, and its soil (the pile where it is, the same grid), with no settling."""
    n_particles, slots = state_layout(state)
    _, block = split_soil(state)
    soil = None
    if block is not None:
        x, y, half, cell = SoilSim.block_geometry(block)
        soil = SoilConfig(pile_xy=(x, y), pile_half_size=half, cell=cell)
    return Scene(SceneConfig(n_particles=n_particles, max_obstacles=slots, settle_time=0.0,
                             fill=soil is None, soil=soil))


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
        self.soil = None
        if self.config.soil is not None:
            self.soil = SoilSim(self, self.config.soil)
            self.soil.add_to_spec(spec)
        self._add_obstacle_slots(spec)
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
        self.particle_bodies = np.array(
            [m.body(f'particle_{i}').id for i in range(self.config.n_particles)], dtype=int)
        self._particle_mass = m.body_mass[self.particle_bodies].copy()
        # Per geom: the particle it is (-1: none), and whether it is the bucket's (riding).
        self._geom_particle = np.full(m.ngeom, -1, dtype=int)
        self._geom_particle[[m.geom(f'particle_{i}').id
                             for i in range(self.config.n_particles)]] = np.arange(
                                 self.config.n_particles)
        self._geom_bucket = np.zeros(m.ngeom, dtype=bool)
        self._geom_bucket[self.bucket_geoms] = True
        if self.soil is not None:
            self.soil.bind()
        # Obstacle slots: one mocap body with one cylinder each (see _add_obstacle_slots).
        k = self.config.max_obstacles
        self.obstacle_geoms = np.array([m.geom(f'obstacle_{i}').id for i in range(k)], dtype=int)
        self.obstacle_mocap = np.array([m.body_mocapid[m.body(f'obstacle_{i}').id]
                                        for i in range(k)], dtype=int)
        # The bounding-volume node of each slot's body (one geom: its root), in the body frame.
        self._obstacle_bvh = np.array([m.body_bvhadr[m.body(f'obstacle_{i}').id]
                                       for i in range(k)], dtype=int)
        self._obstacle_contype = m.geom_contype[self.obstacle_geoms].copy()
        self._obstacle_conaffinity = m.geom_conaffinity[self.obstacle_geoms].copy()
        self._obs_used = np.zeros(k, dtype=bool)
        self._obs_size = np.zeros((k, 2))      # radius, height [m]
        self._obs_origin = np.zeros((k, 2))    # x, y [m] at _obs_t0
        self._obs_vel = np.zeros((k, 2))       # [m/s]
        self._obs_t0 = 0.0
        self._obs_moving = False
        # The truck's glide (move_truck): None, or (t0, duration, start pose, change of pose).
        self._glide = None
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
        self._footprints()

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

    def _add_obstacle_slots(self, spec) -> None:
        """Add max_obstacles mocap bodies with one upright cylinder each (class "obstacle").

        Added here rather than in scene.xml so that their number is a parameter and that the
        model's other readers (the URDF, the collision core) never see them. A mocap body is
        kinematic: an obstacle pushes the machine and the payload and nothing pushes it back,
        and MuJoCo makes no contacts between it and the ground or the truck (no degrees of
        freedom on either side).
        """
        default = spec.find_default('obstacle')
        for i in range(self.config.max_obstacles):
            body = spec.worldbody.add_body(name=f'obstacle_{i}', mocap=True,
                                           pos=[0.0, 0.0, _PARKED_Z])
            if default is not None:
                body.add_geom(default, name=f'obstacle_{i}')
            else:  # a scene file without the class
                body.add_geom(name=f'obstacle_{i}', type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                              size=[_PARKED_SIZE, _PARKED_SIZE, 0.0],
                              rgba=[0.55, 0.85, 0.15, 1.0])

    def _footprints(self) -> None:
        """Read from the model what an obstacle may not be placed over.

        The machine: its undercarriage (base_link's geoms, a rectangle about the swing axis) and
        the turret's swing circle (the farthest corner of any turret geom from the swing axis:
        the counterweight's, at 3.04 m; its tail, 2.75 m, is the edge's middle). The truck: the
        rectangle in its own frame that holds the bounding boxes of all its geoms.
        """
        m, d = self.model, self.data
        base = [g for g in self.machine_geoms if m.geom_bodyid[g] == m.body('base_link').id]
        pts = _geom_box_corners(m, d, base)[:, :2]
        self.undercarriage = ((float(pts[:, 0].min()), float(pts[:, 0].max())),
                              (float(pts[:, 1].min()), float(pts[:, 1].max())))
        turret = [g for g in self.machine_geoms if m.geom_bodyid[g] == self.turret_body]
        self.swing_axis = d.xpos[self.turret_body][:2].copy()
        pts = _geom_box_corners(m, d, turret)[:, :2] - self.swing_axis
        self.swing_radius = float(np.linalg.norm(pts, axis=1).max())
        x, y, yaw = self.truck_pose()
        c, s = math.cos(yaw), math.sin(yaw)
        pts = _geom_box_corners(m, d, self.truck_geoms)[:, :2] - [x, y]
        local = pts @ np.array([[c, -s], [s, c]])
        self.truck_footprint = ((float(local[:, 0].min()), float(local[:, 0].max())),
                                (float(local[:, 1].min()), float(local[:, 1].max())))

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
        """Put the machine, the payload and the truck back in their starting state (the truck at
        once), and remove the obstacles."""
        m, d, cfg = self.model, self.data, self.config
        self.wake()
        mujoco.mj_resetData(m, d)
        d.qpos[self.qadr] = cfg.start_joints
        self._glide = None
        self._clear_obstacles()
        self._place_truck(*cfg.truck_pose)
        mujoco.mj_forward(m, d)
        filled = self._fill_bucket()
        if self.soil is not None:
            self.soil.reset(keep=filled)
        self._command[:] = 0.0
        self._command_time = -math.inf
        self._engage_brakes()
        steps = int(round(cfg.settle_time / m.opt.timestep)) if cfg.n_particles else 0
        for _ in range(steps):
            mujoco.mj_step(m, d)
        d.qvel[:] = 0.0
        d.time = 0.0
        mujoco.mj_forward(m, d)

    def _fill_bucket(self) -> int:
        """Place the particles on a grid inside the bucket cavity, or off to the side; return how
        many are in the cavity."""
        cfg = self.config
        if not cfg.n_particles:
            return 0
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
        return min(len(grid), cfg.n_particles) if cfg.fill else 0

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
        A command, set_truck_pose, move_truck, set_obstacles, reset and apply_state_vector wake
        it, and so does a write to the data's qpos, qvel, qfrc_applied, xfrc_applied or mocap
        poses; other writes (to the model, say) need a wake() first. While the truck glides or
        an obstacle moves, the site does not sleep.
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
            if self.soil is not None:
                self.soil.step()
            if self._glide is not None or self._obs_moving:
                self._move_kinematic()  # and no sleep while something moves on its own
            elif self.braked and self._sleep_steps:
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
        """Move the truck at once (its frame on the ground, yaw only); a glide in progress ends.
        Raises ValueError if refused."""
        reason = self.check_truck_pose(x, y, yaw)
        if reason:
            raise ValueError(reason)
        self.wake()
        self._end_glide()
        self._place_truck(x, y, yaw)
        mujoco.mj_forward(self.model, self.data)

    def move_truck(self, x: float, y: float, yaw: float,
                   duration: Optional[float] = None) -> str:
        """Start the truck gliding to a pose; return a sentence saying what was done.

        Over `duration` [s] of sim time (default SceneConfig.truck_move_time) the truck's x, y
        and yaw (the short way round) follow a quintic smoothstep from where it is now, from
        rest to rest; step() moves it, and truck_pose() says where it is. The particles in its
        bed ride along (_carry_load). A move while it glides starts a new glide from where it
        is. It moves at once when duration is 0, and when the straight path would take it over
        the machine (it cannot drive through it). Raises ValueError if the pose is refused.
        """
        reason = self.check_truck_pose(x, y, yaw)
        if reason:
            raise ValueError(reason)
        duration = self.config.truck_move_time if duration is None else float(duration)
        if not math.isfinite(duration) or duration < 0.0:
            raise ValueError(f'the truck move time must be a finite time >= 0 s, got {duration}')
        x0, y0, yaw0 = self.truck_pose()
        delta = (x - x0, y - y0, _wrap(yaw - yaw0))
        target = f'x={x:.3f} m, y={y:.3f} m, yaw={math.degrees(yaw):.2f} deg'
        machine = _rect_corners(*MACHINE_KEEP_OUT, 0.0, 0.0, 0.0)
        crosses = any(_rects_overlap(_rect_corners(
            *TRUCK_FOOTPRINT, x0 + s * delta[0], y0 + s * delta[1], yaw0 + s * delta[2]),
            machine) for s in np.linspace(0.0, 1.0, 41))
        if duration <= 0.0 or crosses:
            self.set_truck_pose(x, y, yaw)
            why = ('the straight path from x={:.3f} m, y={:.3f} m would take it over the '
                   'machine'.format(x0, y0) if crosses and duration > 0.0
                   else 'truck_move_time is 0')
            return f'truck moved to {target} at once ({why})'
        self.wake()
        self._end_glide()
        self._glide = (self.data.time, duration, (x0, y0, yaw0), delta)
        return (f'truck moving to {target} over {duration:.2f} s of sim time, from '
                f'x={x0:.3f} m, y={y0:.3f} m, yaw={math.degrees(yaw0):.2f} deg; '
                '/sim/truck_pose says where it is')

    @property
    def truck_moving(self) -> bool:
        """Whether the truck is gliding (move_truck)."""
        return self._glide is not None

    def _end_glide(self) -> None:
        if self._glide is not None:
            self._glide = None
            if len(self.particle_bodies):
                self.data.xfrc_applied[self.particle_bodies, :3] = 0.0

    def _move_kinematic(self) -> None:
        """After a physics step: the gliding truck and the moving obstacles to where they are
        at the new sim time."""
        d = self.data
        if self._glide is not None:
            t0, duration, (x0, y0, yaw0), (dx, dy, dyaw) = self._glide
            tau = (d.time - t0) / duration
            s, ds, dds = smoothstep5(tau)
            before = self.truck_pose()
            now = (x0 + s * dx, y0 + s * dy, yaw0 + s * dyaw)
            # The frame's acceleration: d2/dt2 of x(s(t)) = dds * dx / T^2, and so on.
            accel = (dds * dx / duration ** 2, dds * dy / duration ** 2)
            rates = (ds * dyaw / duration, dds * dyaw / duration ** 2)
            self._carry_load(before, now, accel, rates)
            self._place_truck(*now)
            if tau >= 1.0:
                self._end_glide()
        if self._obs_moving:
            pos = self._obs_origin + self._obs_vel * (d.time - self._obs_t0)
            used = self._obs_used
            d.mocap_pos[self.obstacle_mocap[used], :2] = pos[used]

    def _carry_load(self, before, now, accel, rates) -> None:
        """Carry the particles in the bed with the truck's step, and give them its inertia.

        A mocap body has no velocity for MuJoCo's contacts: its moving floor would slide under
        a resting load, and only the walls would shove it along. So the particles in the bed
        (payload_status's test, the bucket's excluded) take the truck's rigid step, and feel
        the frame's acceleration as a force -m a (translation, and yaw's tangential and
        centripetal terms; Coriolis, below 2 m/s^2 for a particle at 1 m/s and a yaw rate of
        1 rad/s, is left out): the bed's dynamics in its own, accelerating frame. Within the
        friction (about 0.8 g) the load rides still; beyond it, it slides against the walls.
        """
        if not len(self.particle_qadr):
            return
        d = self.data
        _, in_truck = self._payload_masks(before)
        forces = d.xfrc_applied[self.particle_bodies]
        forces[:, :3] = 0.0
        if in_truck.any():
            adr = self.particle_qadr[in_truck]
            xy = d.qpos[np.stack([adr, adr + 1], 1)]
            c0, s0 = math.cos(before[2]), math.sin(before[2])
            local = (xy - before[:2]) @ np.array([[c0, -s0], [s0, c0]])
            c1, s1 = math.cos(now[2]), math.sin(now[2])
            arm = local @ np.array([[c1, s1], [-s1, c1]])  # from the truck's origin, world axes
            d.qpos[adr] = now[0] + arm[:, 0]
            d.qpos[adr + 1] = now[1] + arm[:, 1]
            rate, rate_dot = rates
            ax = accel[0] - rate_dot * arm[:, 1] - rate * rate * arm[:, 0]
            ay = accel[1] + rate_dot * arm[:, 0] - rate * rate * arm[:, 1]
            mass = self._particle_mass[in_truck]
            forces[in_truck, 0] = -mass * ax
            forces[in_truck, 1] = -mass * ay
        d.xfrc_applied[self.particle_bodies] = forces

    def _place_truck(self, x: float, y: float, yaw: float) -> None:
        self.data.mocap_pos[self.truck_mocap] = [x, y, 0.0]
        self.data.mocap_quat[self.truck_mocap] = yaw_to_quat(yaw)

    def truck_pose(self) -> Tuple[float, float, float]:
        """Return the truck's x [m], y [m] and yaw [rad] in the world (= base_link) frame."""
        pos = self.data.mocap_pos[self.truck_mocap]
        return float(pos[0]), float(pos[1]), quat_to_yaw(self.data.mocap_quat[self.truck_mocap])

    # --- obstacles ------------------------------------------------------------------------------
    def check_obstacles(self, x, y, radius, height, vx, vy) -> Optional[str]:
        """Return why a set of upright cylinders is refused, or None if it is acceptable.

        Each: finite, radius in (0, 3] m, height in (0, 10] m, ground speed at most 5 m/s, and
        not standing over the machine (its undercarriage or the turret's swing circle) or the
        truck (where it is, and where it glides to). At most max_obstacles of them.
        """
        arrays = [np.asarray(a, dtype=float).reshape(-1) for a in (x, y, radius, height, vx, vy)]
        sizes = [a.size for a in arrays]
        if len(set(sizes)) != 1:
            return ('x, y, radius, height, vx and vy must have the same length (one entry per '
                    f'cylinder); got {", ".join(map(str, sizes))}')
        n, slots = sizes[0], self.config.max_obstacles
        if n > slots:
            return (f'{n} cylinders asked for, but the simulator has {slots} obstacle slots '
                    '(the read-only parameter max_obstacles)')
        trucks = [self.truck_pose()]
        if self._glide is not None:
            _, _, (x0, y0, yaw0), (dx, dy, dyaw) = self._glide
            trucks.append((x0 + dx, y0 + dy, yaw0 + dyaw))
        for i, (cx, cy, r, h, ux, uy) in enumerate(zip(*arrays)):
            where = f'cylinder {i} at ({cx:.2f}, {cy:.2f}) m'
            if not all(map(math.isfinite, (cx, cy, r, h, ux, uy))):
                return (f'cylinder {i}: every value must be finite, got x={cx}, y={cy}, '
                        f'radius={r}, height={h}, vx={ux}, vy={uy}')
            if not 0.0 < r <= OBSTACLE_RADIUS:
                return f'{where}: radius {r:g} m is outside (0, {OBSTACLE_RADIUS:g}] m'
            if not 0.0 < h <= OBSTACLE_HEIGHT:
                return f'{where}: height {h:g} m is outside (0, {OBSTACLE_HEIGHT:g}] m'
            if math.hypot(ux, uy) > OBSTACLE_SPEED:
                return (f'{where}: its speed {math.hypot(ux, uy):.2f} m/s is over '
                        f'{OBSTACLE_SPEED:g} m/s')
            axis = math.hypot(cx - self.swing_axis[0], cy - self.swing_axis[1])
            if axis < self.swing_radius + r or _circle_meets_rect(cx, cy, r, *self.undercarriage):
                return (f'{where} with radius {r:.2f} m stands over the machine (its '
                        'undercarriage, and the circle of radius '
                        f'{self.swing_radius:.2f} m that the turret swings through); place its '
                        f'centre at least {self.swing_radius + r:.2f} m from the swing axis '
                        f'(it is {axis:.2f} m from it)')
            for k, (tx, ty, tyaw) in enumerate(trucks):
                c, s = math.cos(tyaw), math.sin(tyaw)
                lx, ly = c * (cx - tx) + s * (cy - ty), -s * (cx - tx) + c * (cy - ty)
                if _circle_meets_rect(lx, ly, r, *self.truck_footprint):
                    pose = (f'at x={tx:.2f} m, y={ty:.2f} m, yaw {math.degrees(tyaw):.1f} deg'
                            + (' (where it is gliding to)' if k else ''))
                    return (f'{where} with radius {r:.2f} m stands over the truck {pose}; '
                            'place it clear of the truck')
        return None

    def set_obstacles(self, x, y, radius, height, vx, vy) -> None:
        """Replace every obstacle by these upright cylinders on the ground (empty: none).

        Cylinder i takes slot i: its geom's size, bounding sphere (geom_rbound) and box
        (geom_aabb, which the broad and mid phases and the rays read) are set in the model,
        its contacts turned on, and its mocap body put with its centre at height / 2. Each
        moves at its constant ground velocity from now on (step()). Raises ValueError (and
        changes nothing) if check_obstacles refuses them.
        """
        reason = self.check_obstacles(x, y, radius, height, vx, vy)
        if reason:
            raise ValueError(reason)
        before = self.obstacles()
        self._place_all(x, y, radius, height, vx, vy)
        # Nor where the arm is now: the contact would throw the arm off its brakes.
        for i in np.nonzero(self._obs_used)[0]:
            g = int(self.obstacle_geoms[i])
            d, k = min((mujoco.mj_geomDistance(self.model, self.data, g, int(k), 0.5, None),
                        int(k)) for k in self.machine_geoms)
            if d < 0.05:
                name = self.model.geom(k).name
                b = before
                self._place_all(b['x'], b['y'], b['radius'], b['height'], b['vx'], b['vy'])
                raise ValueError(
                    f'cylinder {i} at ({float(np.asarray(x).reshape(-1)[i]):.2f}, '
                    f'{float(np.asarray(y).reshape(-1)[i]):.2f}) m would stand in the arm '
                    f'where it is now ({d:.2f} m from its {name}); place it clear of the arm, '
                    'or move the arm first; nothing was changed')

    def _place_all(self, x, y, radius, height, vx, vy) -> None:
        self.wake()
        self._clear_obstacles()
        values = np.column_stack([np.asarray(a, dtype=float).reshape(-1)
                                  for a in (x, y, radius, height, vx, vy)])
        for i, (cx, cy, r, h, ux, uy) in enumerate(values):
            self._place_slot(i, cx, cy, r, h)
            self._obs_vel[i] = (ux, uy)
        self._obs_t0 = self.data.time
        self._obs_moving = bool(np.any(self._obs_vel[self._obs_used] != 0.0))
        mujoco.mj_forward(self.model, self.data)

    def obstacles(self) -> Dict[str, np.ndarray]:
        """The placed cylinders now: slot ids and x, y [m], radius, height [m], vx, vy [m/s]."""
        used = np.nonzero(self._obs_used)[0]
        pos = self.data.mocap_pos[self.obstacle_mocap[used]]
        return {'id': used.astype(int), 'x': pos[:, 0].copy(), 'y': pos[:, 1].copy(),
                'radius': self._obs_size[used, 0].copy(),
                'height': self._obs_size[used, 1].copy(),
                'vx': self._obs_vel[used, 0].copy(), 'vy': self._obs_vel[used, 1].copy()}

    def describe_obstacles(self) -> str:
        """A sentence listing the placed cylinders (for a service's answer and the log)."""
        o = self.obstacles()
        if not len(o['id']):
            return 'no obstacles'
        parts = []
        for k, i in enumerate(o['id']):
            speed = math.hypot(o['vx'][k], o['vy'][k])
            motion = (f'moving at ({o["vx"][k]:.2f}, {o["vy"][k]:.2f}) m/s' if speed > 0.0
                      else 'fixed')
            parts.append(f'{i}: ({o["x"][k]:.2f}, {o["y"][k]:.2f}) m, radius '
                         f'{o["radius"][k]:.2f} m, height {o["height"][k]:.2f} m, {motion}')
        return f'{len(parts)} cylinder{"s" if len(parts) > 1 else ""}: ' + '; '.join(parts)

    def _size_slot(self, i: int, radius: float, half: float) -> None:
        """Size slot i's cylinder, and every bound that MuJoCo computed from its size at compile
        time: the geom's bounding sphere (geom_rbound: narrow-phase and ray culling) and box
        (geom_aabb), and its body's bounding-volume node (bvh_aabb: the broad phase's and
        mj_multiRay's box for the body; left as compiled, the lasers miss the cylinder and the
        machine passes through it)."""
        m, g = self.model, self.obstacle_geoms[i]
        m.geom_size[g] = (radius, half, 0.0)
        m.geom_rbound[g] = math.hypot(radius, half)
        m.geom_aabb[g] = (0.0, 0.0, 0.0, radius, radius, half)
        m.bvh_aabb[self._obstacle_bvh[i]] = (0.0, 0.0, 0.0, radius, radius, half)

    def _place_slot(self, i: int, x: float, y: float, radius: float, height: float) -> None:
        m, g = self.model, self.obstacle_geoms[i]
        half = 0.5 * height
        self._size_slot(i, radius, half)
        m.geom_contype[g] = self._obstacle_contype[i]
        m.geom_conaffinity[g] = self._obstacle_conaffinity[i]
        self.data.mocap_pos[self.obstacle_mocap[i]] = (x, y, half)
        self.data.mocap_quat[self.obstacle_mocap[i]] = (1.0, 0.0, 0.0, 0.0)
        self._obs_used[i] = True
        self._obs_size[i] = (radius, height)
        self._obs_origin[i] = (x, y)

    def _park_slot(self, i: int) -> None:
        m, g = self.model, self.obstacle_geoms[i]
        self._size_slot(i, _PARKED_SIZE, _PARKED_SIZE)
        m.geom_contype[g] = 0
        m.geom_conaffinity[g] = 0
        self.data.mocap_pos[self.obstacle_mocap[i]] = (0.0, 0.0, _PARKED_Z)
        self._obs_used[i] = False
        self._obs_size[i] = 0.0
        self._obs_origin[i] = 0.0
        self._obs_vel[i] = 0.0

    def _clear_obstacles(self) -> None:
        for i in range(self.config.max_obstacles):
            self._park_slot(i)
        self._obs_moving = False

    # --- payload --------------------------------------------------------------------------------
    def particle_positions(self) -> np.ndarray:
        """Return the particles' centres in the world frame, (N, 3) [m]."""
        q = self.data.qpos
        idx = self.particle_qadr[:, None] + np.arange(3)[None, :]
        return q[idx] if len(self.particle_qadr) else np.zeros((0, 3))

    def _payload_masks(self, truck=None) -> Tuple[np.ndarray, np.ndarray]:
        """The particles in the bucket, and those in the bed of the truck at `truck` (x, y,
        yaw; default where it is), the bucket's excluded."""
        pts = self.particle_positions()
        d = self.data
        r = self.config.particle_radius
        rot = d.xmat[self.bucket_body].reshape(3, 3)
        local = (pts - d.xpos[self.bucket_body]) @ rot
        (bx0, bx1), (by0, by1), (bz0, bz1) = BUCKET_CAVITY
        in_bucket = ((local[:, 0] > bx0 - r) & (local[:, 0] < bx1 + r)
                     & (local[:, 1] > by0 - r) & (local[:, 1] < by1 + r)
                     & (local[:, 2] > bz0 - 2 * r) & (local[:, 2] < bz1 + r))
        tx, ty, tyaw = self.truck_pose() if truck is None else truck
        c, s = math.cos(tyaw), math.sin(tyaw)
        dx, dy = pts[:, 0] - tx, pts[:, 1] - ty
        lx, ly = c * dx + s * dy, -s * dx + c * dy
        (tx0, tx1), (ty0, ty1), (tz0, tz1) = BED_INSIDE
        in_truck = ((lx > tx0) & (lx < tx1) & (ly > ty0) & (ly < ty1)
                    & (pts[:, 2] > tz0) & (pts[:, 2] < tz1 + 1.0)) & ~in_bucket
        return in_bucket, in_truck

    def riding(self, in_bucket: np.ndarray) -> np.ndarray:
        """Per particle: whether it touches the bucket, or a particle in the bucket's cavity
        (`in_bucket`, _payload_masks), in MuJoCo's contacts of the last step: it is carried (a
        heap above the cavity's rim, a particle on the bucket's back), not at rest. (One on the
        tracks or the house is spilled.)"""
        d = self.data
        riding = np.zeros(len(self.particle_bodies), dtype=bool)
        if not d.ncon:
            return riding
        g = d.contact.geom[:d.ncon]
        pa, pb = self._geom_particle[g[:, 0]], self._geom_particle[g[:, 1]]
        carried = self._geom_bucket[g]  # (a copy)
        carried[:, 0] |= (pa >= 0) & in_bucket[np.maximum(pa, 0)]
        carried[:, 1] |= (pb >= 0) & in_bucket[np.maximum(pb, 0)]
        riding[pa[(pa >= 0) & carried[:, 1]]] = True
        riding[pb[(pb >= 0) & carried[:, 0]]] = True
        return riding

    def payload_status(self) -> Dict[str, int]:
        """Count the particles in the bucket, in the truck bed, spilled and in flight (with soil,
        the free ones: a parked particle is in no count, see soil_sim.py)."""
        pts = self.particle_positions()
        d = self.data
        r = self.config.particle_radius
        in_bucket, in_truck = self._payload_masks()
        # Spilled: at rest outside the bucket and the bed, on the ground or on anything but the
        # bucket and its load (what rides on them is carried: in flight).
        idx = self.particle_dadr[:, None] + np.arange(3)[None, :]
        speed = np.linalg.norm(d.qvel[idx], axis=1) if len(pts) else np.zeros(0)
        spilled = (((pts[:, 2] < 3.0 * r) | (speed < 0.05)) & ~in_truck & ~in_bucket
                   & ~self.riding(in_bucket))
        total = len(pts)
        if self.soil is not None:
            free = ~self.soil.parked
            in_bucket, in_truck, spilled = in_bucket & free, in_truck & free, spilled & free
            total = int(free.sum())
        counts = {'total': total, 'in_bucket': int(in_bucket.sum()),
                  'in_truck': int(in_truck.sum()), 'spilled': int(spilled.sum())}
        counts['in_flight'] = total - counts['in_bucket'] - counts['in_truck'] - counts['spilled']
        return counts

    # --- state vector shared with the stereo process --------------------------------------------
    def state_vector(self) -> np.ndarray:
        """Return what rendering needs: [time, qpos..., truck x, y, z, qw, qx, qy, qz, then for
        each obstacle slot x, y, radius, height (radius 0: free), and 1000 + the slots]
        (state_layout); with soil, then the soil's block and 1e7 + its size (split_soil)."""
        d = self.data
        slots = np.zeros((self.config.max_obstacles, 4))
        slots[:, :2] = d.mocap_pos[self.obstacle_mocap, :2]
        slots[:, 2:] = self._obs_size
        slots[~self._obs_used] = 0.0
        parts = [[d.time], d.qpos, d.mocap_pos[self.truck_mocap], d.mocap_quat[self.truck_mocap],
                 slots.reshape(-1), [_OBSTACLE_TAG + self.config.max_obstacles]]
        if self.soil is not None:
            block = self.soil.render_block()
            parts += [block, [_SOIL_TAG + block.size]]
        return np.concatenate(parts)

    def apply_state_vector(self, state: Sequence[float]) -> float:
        """Set the kinematic state from state_vector() output; return its time [s].

        A vector from before the obstacles (no slots) is taken too: it shows none.
        """
        state, block = split_soil(state)
        if block is not None and self.soil is None:
            raise ValueError('state vector holds soil; this scene has none (build it with '
                             'scene_for_state)')
        nq = self.model.nq
        _, slots = state_layout(state)
        tagged = bool(state.size) and state[-1] >= _OBSTACLE_TAG
        if tagged and slots != self.config.max_obstacles:
            raise ValueError(f'state vector has {slots} obstacle slots; this scene has '
                             f'{self.config.max_obstacles} (max_obstacles differs between '
                             'processes?)')
        size = 1 + nq + 7 + (4 * slots + 1 if tagged else 0)
        if state.size != size:
            raise ValueError(f'state vector has {state.size} values; this scene needs '
                             f'{size} (n_particles differs between processes?)')
        d = self.data
        self.wake()
        self._end_glide()
        d.time = state[0]
        d.qpos[:] = state[1:1 + nq]
        d.mocap_pos[self.truck_mocap] = state[1 + nq:4 + nq]
        d.mocap_quat[self.truck_mocap] = state[4 + nq:8 + nq]
        values = state[8 + nq:8 + nq + 4 * slots].reshape(-1, 4) if tagged else np.zeros((0, 4))
        for i in range(self.config.max_obstacles):
            if i < len(values) and values[i, 2] > 0.0:
                self._place_slot(i, *values[i])
            elif self._obs_used[i] or not tagged:
                self._park_slot(i)
        self._obs_moving = False  # a picture: the next state says where they went
        if block is not None:
            self.soil.apply_render_block(block)
            self.soil.show_parked()
        mujoco.mj_kinematics(self.model, d)
        # The cameras (and lights) too: mj_kinematics leaves cam_xpos and cam_xmat where the
        # last mj_forward put them, and a renderer would draw the scene from there.
        mujoco.mj_camlight(self.model, d)
        return float(state[0])

    def bucket_pivot(self) -> np.ndarray:
        """Return the bucket pivot (the task-space point) in the world frame [m]."""
        return self.data.xpos[self.bucket_body].copy()

    def clearance(self, distmax: float = 5.0) -> Dict[str, float]:
        """Least distances [m] from the bucket and from the arm to the truck, from the whole
        machine to the obstacles, and the contacts of each.

        Distances beyond distmax are reported as distmax (mj_geomDistance's cut-off);
        machine_obstacle is inf when no obstacle is placed. The pairs are asked in the order of
        the gap between their bounding spheres (geom_rbound), a lower bound of their signed
        distance, until that gap exceeds the least distance found: the same minimum from a few
        calls of mj_geomDistance (asking all 88 pairs of the machine and 8 obstacles took
        2.1 ms a call here).
        """
        m, d = self.model, self.data

        def least(geoms, others) -> float:
            geoms, others = np.asarray(geoms, dtype=int), np.asarray(others, dtype=int)
            gap = (np.linalg.norm(d.geom_xpos[geoms][:, None] - d.geom_xpos[others][None],
                                  axis=2)
                   - m.geom_rbound[geoms][:, None] - m.geom_rbound[others][None]).ravel()
            best = distmax
            for k in np.argsort(gap):
                if gap[k] >= best:
                    break
                a, b = divmod(int(k), len(others))
                best = min(best, mujoco.mj_geomDistance(m, d, int(geoms[a]), int(others[b]),
                                                        distmax, None))
            return best
        truck, machine = set(self.truck_geoms), set(self.machine_geoms)
        placed = self.obstacle_geoms[self._obs_used]
        obstacles = set(placed.tolist())
        contacts = obstacle_contacts = 0
        for i in range(d.ncon):
            g1, g2 = d.contact[i].geom1, d.contact[i].geom2
            if (g1 in machine and g2 in truck) or (g2 in machine and g1 in truck):
                contacts += 1
            elif (g1 in machine and g2 in obstacles) or (g2 in machine and g1 in obstacles):
                obstacle_contacts += 1
        return {'bucket_truck': float(least(self.bucket_geoms, self.truck_geoms)),
                'arm_truck': float(least(self.arm_geoms, self.truck_geoms)),
                'contacts': int(contacts),
                'machine_obstacle': (float(least(self.machine_geoms, placed)) if len(placed)
                                     else math.inf),
                'obstacle_contacts': int(obstacle_contacts)}
