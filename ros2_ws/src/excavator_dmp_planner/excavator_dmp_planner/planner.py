"""The planner's logic behind the ROS services (no rclpy).

It owns the DMP library on disk, learns entries from demonstration bags, and plans truck-loading
motions: it picks the primitive (by the truck's side when none is named), takes the start from the
current joints (FK) or the request, the goal from the perceived load goal or the request, plans
until the goal is reached at rest, slows the plan down (a longer tau, the DMP's temporal scaling)
until every joint is within its speed limit, and checks the whole plan against the machine's
reach and joint limits. Every refusal is a sentence a person can act on.
"""
from dataclasses import dataclass, field
import math
from pathlib import Path
import threading
from typing import Dict, List, Optional, Sequence

from excavator_description.kinematics import ExcavatorKinematics
import numpy as np

from .demo_bag import DemoBagError, read_demo
from .dmp import DMP, DMPConfig, finish, Plan
from .library import load_library, save_primitive, validate_name

DIMS = ('x', 'y', 'z', 'q')
SIDES = ('left', 'right')


@dataclass
class PlannerConfig:
    """Parameters of planning. Units: s, m, rad."""

    dt: float = 0.01                 # [s] plan sample spacing
    # The DMP runs until the pivot is within pos_tol of the goal, q within q_tol and every
    # rate below vel_tol; then a quintic blend of finish_time brings it to the goal at rest
    # (dmp.finish). The DMP's own last centimetre would take as long as the whole move. With
    # finish_time 0 the DMP alone runs until within the tolerances, and stops there.
    pos_tol: float = 0.04            # [m]
    q_tol: float = 0.04              # [rad]
    vel_tol: float = 0.1             # [m/s], [rad/s]
    finish_time: float = 0.2         # [s]
    earliest: float = 0.7            # the hand-over comes at earliest x tau or later (a
    # demonstration's trimmed tail, the machine settling, is still part of its tau)
    max_duration_factor: float = 3.0  # plans are cut at this times tau (never reached)
    goal_max_age: float = 2.0        # [s] of sim time: an older load goal is refused
    tau_scale: float = 1.0           # plan duration relative to the demonstration's
    speed_margin: float = 0.95       # joint speeds stay below this share of their limits
    effort_margin: float = 0.9       # feed-forward efforts stay below this share of the limits
    payload_kg: float = 1600.0       # [kg] in the bucket, for the effort check (full bucket)
    effort_stride: int = 10          # check the efforts every this many points (0.1 s at dt 0.01)
    # Stiffer than the classic K = 100, alpha = 4: plans to new goals converge at 1.5 tau
    # instead of 2.1 tau, with 100 kernels to keep the reproduction error near 1.6 mm.
    n_basis: int = 100
    K: float = 400.0
    alpha: float = 5.0


@dataclass
class LoadGoalState:
    """The latest perceived load goal."""

    goal: np.ndarray                 # x, y, z [m], q [rad]
    side: str                        # 'left' or 'right'
    stamp: float                     # [s] sim time of the data it came from


@dataclass
class PlanResult:
    success: bool
    message: str
    primitive: str = ''
    goal: np.ndarray = field(default_factory=lambda: np.zeros(4))
    plan: Optional[Plan] = None
    joint_speed_ratio: float = 0.0   # highest |qd| / limit along the plan


@dataclass
class LearnResult:
    success: bool
    message: str
    fit_rms: float = 0.0             # [m] position RMS of the reproduction
    samples: int = 0


def _finite4(name: str, value: Sequence[float]) -> Optional[str]:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (4,):
        return f'{name} must have 4 values (x, y, z [m], q [rad]), got {arr.size}'
    if not np.all(np.isfinite(arr)):
        return f'{name} must be finite, got {arr.tolist()}'
    return None


def position_rms(dmp: DMP) -> float:
    """Euclidean RMS [m] of the x, y, z reproduction errors of a primitive."""
    return float(math.sqrt(np.sum(np.square(dmp.fit_rms[:3]))))


class Planner:
    """The DMP library and planning, thread-safe."""

    def __init__(self, library_dir: str, config: Optional[PlannerConfig] = None,
                 kinematics: Optional[ExcavatorKinematics] = None):
        self.config = config or PlannerConfig()
        self.kin = kinematics or ExcavatorKinematics()
        self.library_dir = Path(library_dir).expanduser()
        self.lock = threading.Lock()
        self.primitives: Dict[str, DMP] = {}
        self.load_errors: List[str] = []
        self.reload()

    # --- the library ------------------------------------------------------------------------
    def reload(self) -> List[str]:
        """(Re)load every primitive file; return the errors of the files skipped."""
        with self.lock:
            if self.library_dir.is_dir():
                self.primitives, self.load_errors = load_library(self.library_dir)
            else:
                self.primitives, self.load_errors = {}, []
            return list(self.load_errors)

    def names(self) -> List[str]:
        with self.lock:
            return sorted(self.primitives)

    def entries(self) -> List[DMP]:
        with self.lock:
            return [self.primitives[n] for n in sorted(self.primitives)]

    def learn(self, bag_path: str, name: str, topic: str = '',
              reverse: bool = False) -> LearnResult:
        """Learn (or replace) a library entry from one demonstration bag.

        reverse: learn the demonstration played backwards in time, the way back from the truck
        along the demonstrated path (lifting over the wall where the load lifted over it).
        """
        try:
            validate_name(name)
        except ValueError as exc:
            return LearnResult(False, str(exc))
        if not bag_path:
            return LearnResult(False, 'bag_path is empty; give a rosbag2 directory.')
        try:
            demo = read_demo(bag_path, topic or '/joint_states', self.kin)
        except DemoBagError as exc:
            return LearnResult(False, str(exc))
        cfg = self.config
        t, task = demo.t, demo.task
        if reverse:
            t, task = t[-1] - t[::-1], task[::-1]
        try:
            dmp = DMP.fit([(t, task)], dims=DIMS,
                          config=DMPConfig(n_basis=cfg.n_basis, K=cfg.K, alpha=cfg.alpha))
        except ValueError as exc:
            return LearnResult(False, f'cannot learn from {bag_path}: {exc}',
                               samples=len(demo.t))
        rms = position_rms(dmp)
        try:
            self.library_dir.mkdir(parents=True, exist_ok=True)
            save_primitive(self.library_dir, name, dmp, sources=[str(Path(bag_path).resolve())],
                           metadata={'topic': demo.topic, 'bag_samples': int(len(demo.t)),
                                     'reversed': bool(reverse)})
        except OSError as exc:
            return LearnResult(False, f'learned {name} but cannot save it in '
                               f'{self.library_dir}: {exc}', rms, len(demo.t))
        self.reload()
        how = ' (played backwards)' if reverse else ''
        return LearnResult(True, f'learned {name}{how} from {len(demo.t)} joint states of '
                           f'{bag_path}: tau {dmp.tau:.2f} s, reproduction RMS '
                           f'{rms * 1000:.1f} mm', rms, len(demo.t))

    # --- planning ---------------------------------------------------------------------------
    def plan(self, primitive: str = '', start: Optional[Sequence[float]] = None,
             goal: Optional[Sequence[float]] = None, joints: Optional[Sequence[float]] = None,
             load_goal: Optional[LoadGoalState] = None, now: float = 0.0,
             time_scale: float = 0.0, payload_kg: Optional[float] = None) -> PlanResult:
        """Plan a load. start/goal None: from the joints (FK) / to the load goal.

        time_scale: the plan's duration over the demonstration's (0: 1, the demonstration's
        pace), times the config's tau_scale; the plan is slowed down from there if the limits
        need it. payload_kg: [kg] in the bucket for the effort check (None: the config's).
        """
        cfg = self.config
        if not (time_scale == 0.0 or 0.2 <= time_scale <= 5.0):
            return PlanResult(False, "time_scale must be 0 (the demonstration's pace) or "
                              f'within [0.2, 5], got {time_scale}.')
        if payload_kg is not None and not (math.isfinite(payload_kg) and payload_kg >= 0.0):
            return PlanResult(False, f'payload_kg must be finite and >= 0, got {payload_kg}.')
        with self.lock:
            library = dict(self.primitives)
        if not library:
            return PlanResult(False, f'the DMP library in {self.library_dir} is empty: learn a '
                              'primitive first (learn_from_bag, or scripts/learn.sh BAG NAME).')
        # The goal: the request's, or the perceived one if it is fresh.
        if goal is not None:
            why = _finite4('goal', goal)
            if why:
                return PlanResult(False, why + '.')
            g = np.asarray(goal, dtype=float)
        else:
            if load_goal is None:
                return PlanResult(False, 'no load goal has been perceived yet (/truck/load_goal)'
                                  '; give a goal with use_goal, or start perception.')
            age = now - load_goal.stamp
            if age < -0.1:
                return PlanResult(False, f'the perceived load goal is stamped {-age:.2f} s in '
                                  'the future: was the simulator reset? Wait for a new one.')
            if age > cfg.goal_max_age:
                return PlanResult(False, f'the perceived load goal is {age:.2f} s old, older '
                                  f'than goal_max_age {cfg.goal_max_age:.2f} s: is perception '
                                  'still seeing the truck?')
            g = np.asarray(load_goal.goal, dtype=float)
            why = _finite4('the perceived load goal', g)
            if why:
                return PlanResult(False, why + '.')
        # The primitive: named, or chosen by the truck's side.
        if not primitive:
            if load_goal is None or load_goal.side not in SIDES:
                return PlanResult(False, 'no primitive named and no truck side perceived; name '
                                  f'one of {", ".join(sorted(library))}.', goal=g)
            primitive = f'load_{load_goal.side}'
        dmp = library.get(primitive)
        if dmp is None:
            return PlanResult(False, f'unknown primitive {primitive!r}; the library has '
                              f'{", ".join(sorted(library))}.', primitive, g)
        # The start: the request's, or FK of the current joints.
        if start is not None:
            why = _finite4('start', start)
            if why:
                return PlanResult(False, why + '.', primitive, g)
            x0 = np.asarray(start, dtype=float)
            seed = None
        else:
            if joints is None:
                return PlanResult(False, 'no joint state received yet (/joint_states); is the '
                                  'simulator or the machine running? Or give use_start.',
                                  primitive, g)
            seed = np.asarray(joints, dtype=float)
            if seed.shape != (4,) or not np.all(np.isfinite(seed)):
                return PlanResult(False, f'the current joint state is not usable: {seed}.',
                                  primitive, g)
            x0 = self.kin.fk(seed)
        reach = self.kin.ik(g, seed if seed is not None else self.kin.nominal)
        if not reach.success:
            return PlanResult(False, f'the goal {np.round(g, 3).tolist()} cannot be reached: '
                              f'{reach.reason}', primitive, g)
        payload = cfg.payload_kg if payload_kg is None else payload_kg
        return self._plan_within_limits(dmp, primitive, x0, g, seed,
                                        time_scale or 1.0, payload)

    def _plan_within_limits(self, dmp: DMP, primitive: str, x0: np.ndarray, g: np.ndarray,
                            seed: Optional[np.ndarray], time_scale: float = 1.0,
                            payload_kg: float = 0.0) -> PlanResult:
        cfg = self.config
        # pos_tol bounds the Euclidean x, y, z error: each axis gets pos_tol / sqrt(3).
        tol = np.array([cfg.pos_tol / math.sqrt(3.0)] * 3 + [cfg.q_tol])
        asked = dmp.tau * cfg.tau_scale * time_scale
        tau = asked
        ratio = 0.0
        for _ in range(6):
            try:
                plan = dmp.plan(x0, g, tau=tau, dt=cfg.dt, pos_tol=tol, vel_tol=cfg.vel_tol,
                                max_duration=cfg.max_duration_factor * tau,
                                earliest=cfg.earliest if cfg.finish_time > 0.0 else 1.0)
            except ValueError as exc:
                return PlanResult(False, f'planning {primitive} failed: {exc}', primitive, g)
            if not plan.reached:
                return PlanResult(False, f'{primitive} did not reach the goal within '
                                  f'{cfg.max_duration_factor * tau:.1f} s; final error '
                                  f'{np.round(plan.final_error, 4).tolist()}', primitive, g)
            blend = 0
            if cfg.finish_time > 0.0:
                # Slowed down, the blend is stretched with the rest of the plan.
                n_dmp = len(plan.t)
                plan = finish(plan, cfg.finish_time * tau / asked)
                blend = len(plan.t) - n_dmp + 1
            ik = self.kin.ik_trajectory(plan.pos, plan.vel,
                                        seed if seed is not None else self.kin.nominal)
            if not ik.success:
                t_bad = plan.t[ik.bad_index] if ik.bad_index >= 0 else float('nan')
                return PlanResult(False, f"the plan leaves the machine's reach or joint limits "
                                  f'at t = {t_bad:.2f} s (point {ik.bad_index}): {ik.reason}',
                                  primitive, g, plan)
            ratio = float(np.max(np.abs(ik.qd) / self.kin.velocity_limit))
            effort = self._effort_ratio(plan.t, ik.q, ik.qd, payload_kg, blend)
            if ratio <= cfg.speed_margin and effort > cfg.effort_margin:
                # Inertial efforts scale with 1/tau^2 (gravity does not): stretch tau.
                tau *= math.sqrt(effort / cfg.effort_margin) * 1.03
                continue
            if ratio <= cfg.speed_margin:
                slowed = tau / asked
                note = f', slowed down {slowed:.2f}x for the joint speed and effort limits' \
                    if slowed > 1.0 + 1e-9 else ''
                return PlanResult(True, f'planned {primitive}: {len(plan.t)} points over '
                                  f'{plan.t[-1]:.2f} s to {np.round(g, 3).tolist()}, final '
                                  f'error {1000 * np.linalg.norm(plan.final_error[:3]):.2f} mm'
                                  f'{note}', primitive, g, plan, ratio)
            tau *= ratio / cfg.speed_margin * 1.02
        return PlanResult(False, f'{primitive} exceeds the joint speed or effort limits (speed '
                          f'{ratio:.2f}x, effort {effort:.2f}x of the limits) even slowed down; '
                          'check the demonstration.', primitive, g, plan, ratio)

    def _effort_ratio(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray,
                      payload_kg: float, blend: int = 0) -> float:
        """Highest |tau| / effort limit of the rigid-body efforts the plan needs (RNEA), with
        payload_kg [kg] in the bucket: every effort_stride-th point, and each of the last blend
        points (the finishing blend: short, so its peak would fall between the others)."""
        cfg = self.config
        qdd = np.gradient(qd, t, axis=0)
        worst = 0.0
        n = len(t)
        points = sorted(set(range(0, n, max(1, cfg.effort_stride)))
                        | set(range(max(0, n - blend), n)))
        for i in points:
            tau = self.kin.inverse_dynamics(q[i], qd[i], qdd[i], payload_kg=payload_kg,
                                            include_damping=True)
            worst = max(worst, float(np.max(np.abs(tau) / self.kin.effort_limit)))
        return worst
