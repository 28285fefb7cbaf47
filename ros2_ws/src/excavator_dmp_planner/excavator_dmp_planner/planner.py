"""The planner's logic behind the ROS services (no rclpy).

It owns the DMP library on disk, learns entries from demonstration bags, and plans truck-loading
motions: it picks the primitive (by the truck's side when none is named), takes the start from the
current joints (FK) or the request, the goal from the perceived load goal or the request, plans
until the goal is reached at rest, and checks the whole plan against the machine's reach and
joint limits. Every refusal is a sentence a person can act on.

Two timings of the same DMP path (its shape in x, y, z and q):

* 'optimal' (the autonomous load's): the path is kept and re-timed by TOPP-RA (timing.py) to the
  fastest timing that the joint speed, acceleration and effort limits allow, with the bucket's
  payload and with margins kept for the feedback (speed_margin, effort_margin), in one pass;
* 'demonstration' (the paper's): the DMP's own timing at the demonstration's tau (times
  time_scale), slowed down as a whole (a longer tau) until every joint is within its speed and
  effort limits.

Every plan also reports its bound: the least time the limits themselves (no margins) allow along
that path, by the same TOPP-RA, and the plan's time over it.
"""
import copy
from dataclasses import dataclass, field, replace
import math
from pathlib import Path
import threading
from typing import Dict, List, Optional, Sequence, Tuple

from excavator_common.heightfield import BUCKET_TIP
from excavator_description.collision import Cylinder, MachineCollision, TruckGeometry
from excavator_description.kinematics import ExcavatorKinematics
import numpy as np

from .avoid import AvoidConfig, into_reach, keep_clear, Verdict
from .carry import hold_pitch
from .demo_bag import DemoBagError, read_demo
from .dig import (bearing, cut_efforts, DigFit, field_from_map, fit_depth, lowest_points,
                  PileMapState, scaled_weights, soil_efforts, SoilFigures, sweep_cut,
                  turned_goal, TurnedDMP)
from .dmp import DMP, DMPConfig, finish, Plan
from .library import load_library, save_primitive, validate_name
from .timing import Constraints, joint_constraints, Limits, parameterize_each, smooth

DIMS = ('x', 'y', 'z', 'q')
SIDES = ('left', 'right')
TIMINGS = ('demonstration', 'optimal')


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
    # The time-optimal timing: the DMP's path is sampled every path_dt [s of its own timing],
    # and TOPP-RA's grid takes every timing_grid [s of that timing] of it, and a sample inside
    # each segment (each point costs three RNEA).
    path_dt: float = 0.04            # [s]
    timing_grid: float = 0.08        # [s] (the limits are held at a sample inside each too)
    timing_tail: float = 1.0         # [-] every sample over this share of the finishing blend
    # The DMP starts at rest, where dq/ds = 0 and its limits do not bound the timing: the
    # path's own speed and acceleration are bounded too (the demonstration's are 1 and ~0).
    path_speed: float = 3.0          # [-] at most 3x the demonstration's pace
    path_acceleration: float = 20.0  # [1/s]
    timing_smoothing: float = 0.05   # [s] the timing's moving average (timing.smooth): its
    # sddot is continuous, each switch of the bang-bang timing a ramp this long
    optimal_finish_time: float = 0.5  # [s] the blend of an optimal plan: longer, so that the
    # path's end curves gently (the timing makes it fast anyway)
    # Stiffer than the classic K = 100, alpha = 4: plans to new goals converge at 1.5 tau
    # instead of 2.1 tau, with 100 kernels to keep the reproduction error near 1.6 mm.
    n_basis: int = 100
    K: float = 400.0
    alpha: float = 5.0
    # Clearance: every plan is checked against the perceived truck and obstacles with the
    # machine's whole geometry, and bent or refused (avoid.py).
    avoid: AvoidConfig = field(default_factory=AvoidConfig)
    # A dig fitted to a fill (PlanLoad's fill_kg; dig.py): the bucket's heaped capacity, the
    # soil's bulk density for the prediction, the pile map's age limit, the rollout's step.
    bucket_capacity_kg: float = 1840.0  # [kg] 1.15 m^3 at 1600 kg/m^3
    soil_density: float = 1600.0     # [kg/m^3]
    pile_max_age: float = 30.0       # [s] of sim time (the pair sees the pile while it digs)
    dig_fit_dt: float = 0.04         # [s] between the predicted cut's samples
    # The site's soil for the earthmoving equation, and the share of each joint's effort limit
    # a dig may need (quasi-static, gravity with its load plus the cut's resistance): a deeper
    # cut would stall (dig.py); and how far above the ground (rigid: a bucket planned into it
    # stops there against the limits) the bucket's lowest point stays.
    soil_n_gamma: float = 8.0
    dig_effort_share: float = 0.9
    dig_ground_clearance: float = 0.05  # [m]
    # A load with a payload keeps the bucket's pitch at its start (curled, as the dig left
    # it) until its pivot is hold_margin [m] inside the perceived bed's walls (and its cutting
    # edge inside them), then hands the pitch back to the primitive over hold_release [s of
    # path] (carry.py): the heap does not slide over the lip short of the truck.
    hold_load: bool = True
    hold_margin: float = 0.3         # [m]
    hold_release: float = 1.0        # [s] (0.5: the opening's speed limit made loads 0.5 s
    #                                   slower again than 1.0 did)
    # The share of a fitted dig's predicted soil efforts sent to control as feed-forward
    # (TaskTrajectory.efforts; 0: none, the feedback alone takes up the resistance).
    dig_feed_forward: float = 1.0


GROUND = -2            # _fit_dig: a cut that takes the bucket into the ground (not a joint)
DIG_GOAL_STEP = 0.1    # [m] a dig's derived goal is brought in by this towards the swing axis
DIG_GOAL_STEPS = 20    # ... at most this many times
DIG_GOAL_MARGIN = 0.05  # [rad] until its joints are this far inside their limits


@dataclass
class LoadGoalState:
    """The latest perceived load goal."""

    goal: np.ndarray                 # x, y, z [m], q [rad]
    side: str                        # 'left' or 'right'
    stamp: float                     # [s] sim time of the data it came from
    truck: Optional[Tuple[float, float, float, float]] = None   # x, y [m], yaw [rad], walls'
    # top [m] of the perceived truck in base_link


@dataclass
class PlanResult:
    success: bool
    message: str
    primitive: str = ''
    goal: np.ndarray = field(default_factory=lambda: np.zeros(4))
    plan: Optional[Plan] = None
    joint_speed_ratio: float = 0.0   # highest |qd| / limit along the plan
    timing: str = ''                 # 'optimal' or 'demonstration'
    duration: float = math.nan       # [s] of the plan
    duration_bound: float = math.nan  # [s] the least time the limits allow along its path
    clearance: float = math.inf      # [m] least planned clearance to the truck and obstacles
    obstacle: str = ''               # the nearest of them
    bend: str = ''                   # how the path was bent to keep clear ('': not bent)
    predicted_fill_kg: float = math.nan  # a dig fitted to a fill: what it is predicted to take
    depth_scale: float = math.nan    # ... and its z forcing's factor
    # ... and (points, 4) [N m] its predicted soil efforts, fed forward (TaskTrajectory.efforts)
    efforts: Optional[np.ndarray] = None

    @property
    def time_over_bound(self) -> float:
        return self.duration / self.duration_bound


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
        self.collision = MachineCollision()
        self.truck_geometry = TruckGeometry()
        self._bed_inside = self.truck_geometry.bed_inside()  # (carry.hold_pitch)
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
             time_scale: float = 0.0, payload_kg: Optional[float] = None,
             timing: str = 'demonstration',
             obstacles: Sequence[Cylinder] = (), fill_kg: float = 0.0,
             pile: Optional[PileMapState] = None) -> PlanResult:
        """Plan a load. start/goal None: from the joints (FK) / to the load goal.

        timing: 'optimal' (TOPP-RA along the DMP's path) or 'demonstration' (the DMP's own,
        uniform tau). time_scale, with 'demonstration': the plan's duration over the
        demonstration's (0: 1, the demonstration's pace), times the config's tau_scale; the plan
        is slowed down from there if the limits need it. With 'optimal': 0 for the fastest
        timing, or >= 1 for that timing slowed down uniformly by this factor. payload_kg: [kg]
        in the bucket for the effort limits (None: the config's). obstacles: the perceived
        ones; the plan keeps clear of them and of the perceived truck (load_goal's) with the
        machine's whole geometry, bent around them if it must be (avoid.py).
        """
        cfg = self.config
        if timing not in TIMINGS:
            return PlanResult(False, f'timing must be one of {", ".join(TIMINGS)}, got '
                              f'{timing!r}.')
        if timing == 'optimal':
            if not (time_scale == 0.0 or 1.0 <= time_scale <= 5.0):
                return PlanResult(False, 'with the optimal timing, time_scale must be 0 (the '
                                  'fastest the limits allow) or within [1, 5] (that timing '
                                  f'slowed down), got {time_scale}.')
        elif not (time_scale == 0.0 or 0.2 <= time_scale <= 5.0):
            return PlanResult(False, "time_scale must be 0 (the demonstration's pace) or "
                              f'within [0.2, 5], got {time_scale}.')
        if payload_kg is not None and not (math.isfinite(payload_kg) and payload_kg >= 0.0):
            return PlanResult(False, f'payload_kg must be finite and >= 0, got {payload_kg}.')
        with self.lock:
            library = dict(self.primitives)
        if not library:
            return PlanResult(False, f'the DMP library in {self.library_dir} is empty: learn a '
                              'primitive first (learn_from_bag, or scripts/learn.sh BAG NAME).')
        # The goal: the request's, or the perceived one if it is fresh; a dig's, with none given:
        # its demonstration's end turned with its start (dig.turned_goal, below).
        dig = primitive.startswith('dig')
        g = None
        if goal is not None:
            why = _finite4('goal', goal)
            if why:
                return PlanResult(False, why + '.')
            g = np.asarray(goal, dtype=float)
        elif not dig:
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
        turn = 0.0
        if dig:   # planned in the frame turned with its start (dig.TurnedDMP)
            turn = bearing(x0) - bearing(dmp.x0)
            if g is None:
                g = turned_goal(dmp, x0)
                # From an entry far out, the demonstration's end (the bucket curled at 3.1 rad)
                # can be past the bucket joint's limit: brought in along the ray until it is
                # DIG_GOAL_MARGIN inside every limit (the load starts where the dig ends: an end
                # on the limit, overshot by the tracking, left the load's start out of reach).
                ref = seed if seed is not None else self.kin.nominal
                for _ in range(DIG_GOAL_STEPS):
                    ik = self.kin.ik(g, ref)
                    if ik.success and np.all(ik.q >= self.kin.lower + DIG_GOAL_MARGIN) and \
                            np.all(ik.q <= self.kin.upper - DIG_GOAL_MARGIN):
                        break
                    r = math.hypot(g[0], g[1])
                    g[:2] *= (r - DIG_GOAL_STEP) / r
        reach = self.kin.ik(g, seed if seed is not None else self.kin.nominal)
        if not reach.success:
            return PlanResult(False, f'the goal {np.round(g, 3).tolist()} cannot be reached: '
                              f'{reach.reason}', primitive, g)
        payload = cfg.payload_kg if payload_kg is None else payload_kg
        around = self._obstacles(load_goal, obstacles)
        fit = None
        if fill_kg:
            dmp, fit, why = self._fit_dig(dmp, primitive, x0, g, fill_kg, pile, now, turn)
            if why:
                return PlanResult(False, why, primitive, g)
        if turn:
            dmp = TurnedDMP(dmp, turn)
        truck = None
        if load_goal is not None and load_goal.truck is not None and \
                all(map(math.isfinite, load_goal.truck)):
            truck = tuple(load_goal.truck[:3])
        result = self._timed(dmp, primitive, x0, g, seed, time_scale, payload, around, timing,
                             truck)
        if fit is not None:
            result.predicted_fill_kg, result.depth_scale = fit.predicted_kg, fit.scale
            if result.success and result.plan is not None and cfg.dig_feed_forward > 0.0:
                result.efforts = cfg.dig_feed_forward * self._soil_efforts(result.plan, pile)
            result.message += (f'; the cut fitted to {fill_kg:.0f} kg: depth x{fit.scale:.2f}'
                               f'{fit.note}, {fit.predicted_kg:.0f} kg predicted on the perceived '
                               'pile')
        return result

    def _timed(self, dmp, primitive, x0, g, seed, time_scale, payload, around, timing,
               truck=None):
        if timing == 'optimal':
            return self._plan_optimal(dmp, primitive, x0, g, seed, time_scale or 1.0, payload,
                                      around, truck)
        return self._plan_within_limits(dmp, primitive, x0, g, seed,
                                        time_scale or 1.0, payload, around, truck)

    def _hold(self, path: Plan, primitive: str, payload_kg: float, truck,
              stretch: float = 1.0) -> Tuple[Plan, str]:
        """A load with a payload, the truck perceived: its pitch held until it is over the bed
        (carry.hold_pitch), and what was done ('' when nothing). stretch: the plan's tau over
        the one asked for (a slowed-down plan's release is as much longer)."""
        cfg = self.config
        if not (cfg.hold_load and truck is not None and payload_kg > 0.0
                and primitive.startswith('load')):
            return path, ''
        held, t_release = hold_pitch(path, truck, self._bed_inside,
                                     BUCKET_TIP, cfg.hold_margin, cfg.hold_release * stretch)
        if t_release is None:
            return path, ''
        return held, (f'the pitch held at {held.pos[0, 3]:.2f} rad until over the bed '
                      f'(t = {t_release:.2f} s of the path); ')

    # --- the dig's depth --------------------------------------------------------------------
    def _fit_dig(self, dmp: DMP, primitive: str, x0: np.ndarray, g: np.ndarray,
                 fill_kg: float, pile: Optional[PileMapState], now: float, turn: float = 0.0):
        """(the DMP with its z forcing scaled to cut fill_kg, the DigFit, '') or (None, None,
        why it cannot be fitted); see dig.py."""
        cfg = self.config
        if not primitive.startswith('dig'):
            return None, None, (f'fill_kg is for a dig primitive (named dig...), not '
                                f'{primitive!r}; give 0 for a load or a return.')
        if not (math.isfinite(fill_kg) and 0.0 < fill_kg <= cfg.bucket_capacity_kg):
            return None, None, (f'fill_kg must be in (0, {cfg.bucket_capacity_kg:g}] kg (the '
                                f"bucket's heaped capacity), got {fill_kg:g}.")
        if pile is None:
            return None, None, ('no pile map has been perceived yet (perception/pile_map): is '
                                'the terrain node running? Or give fill_kg 0 for the '
                                "demonstration's depth.")
        if now - pile.stamp > cfg.pile_max_age or now - pile.stamp < -0.1:
            return None, None, (f'the perceived pile map is {now - pile.stamp:.1f} s old (at '
                                f'most pile_max_age {cfg.pile_max_age:g} s): is the terrain '
                                'node still seeing the pile?')
        field0 = field_from_map(pile, cfg.soil_density)
        tau = dmp.tau * cfg.tau_scale
        dt = max(cfg.dig_fit_dt, tau / 2000.0)

        def scaled(k: float) -> DMP:
            out = copy.copy(dmp)
            out.weights = scaled_weights(dmp.weights, 2, k)
            return out

        soil = SoilFigures(density=cfg.soil_density, n_gamma=cfg.soil_n_gamma)
        limits = cfg.dig_effort_share * self.kin.effort_limit
        tried = {}

        def rollout(k: float):
            """(predicted fill [kg], the most effort over its limit's share, which joint)."""
            if k not in tried:
                plan = TurnedDMP(scaled(k), turn).plan(
                    x0, g, tau=tau, dt=dt, pos_tol=self._tolerances(), vel_tol=cfg.vel_tol,
                    max_duration=cfg.max_duration_factor * tau)
                sweep = sweep_cut(plan.pos, copy.deepcopy(field0), cfg.bucket_capacity_kg,
                                  dt=dt)
                low = float(lowest_points(plan.pos).min())
                if low < cfg.dig_ground_clearance:   # into the ground: it would stall there
                    tried[k] = (sweep.taken, math.inf, GROUND)
                    return tried[k]
                ik = self.kin.ik_trajectory(plan.pos, None, self.kin.nominal)
                if ik.success:
                    tau_j = cut_efforts(sweep, ik.q, soil, self.kin.fk_batch, self._gravity)
                    share = np.abs(tau_j).max(axis=0) / limits
                    worst = int(np.argmax(share))
                    tried[k] = (sweep.taken, float(share[worst]), worst)
                else:   # out of reach (a cut too deep): as bad as a stall, the fit backs off
                    tried[k] = (sweep.taken, math.inf, -1)
            return tried[k]
        try:
            fit = fit_depth(lambda k: rollout(k)[0], fill_kg)
            why = ''
            _, share, joint = rollout(fit.scale)
            if share > 1.0:   # it would stall: the deepest cut within the efforts, by bisection
                low, high = 0.2, fit.scale
                stall = (f'the {self.kin.joint_names[joint]} at {share:.2f} of '
                         f'{cfg.dig_effort_share:g} of its effort limit' if joint >= 0
                         else 'the bucket into the ground' if joint == GROUND
                         else 'out of reach')
                if low >= high or rollout(low)[1] > 1.0:
                    # Planned anyway, as shallow as it goes; control holds the arm if it stalls.
                    low = min(low, high)
                    why = f' (even the shallowest cut would stall: {stall})'
                else:
                    for _ in range(8):
                        mid = 0.5 * (low + high)
                        if rollout(mid)[1] > 1.0:
                            high = mid
                        else:
                            low = mid
                    why = (f' (x{fit.scale:.2f} for {fit.predicted_kg:.0f} kg would stall or '
                           f'leave the reach: {stall})')
                fit = DigFit(low, rollout(low)[0], len(tried))
        except ValueError as exc:
            return None, None, f'fitting the dig failed: {exc}'
        fit.note = why
        return scaled(fit.scale), fit, ''

    def _soil_efforts(self, plan: Plan, pile: PileMapState) -> np.ndarray:
        """(points, 4) [N m] the soil's predicted efforts along a timed dig (its cut on the
        perceived pile at the plan's own speeds), zero where the IK fails (control refuses
        such a plan anyway)."""
        cfg = self.config
        ik = self.kin.ik_trajectory(plan.pos, None, self.kin.nominal)
        if not ik.success:
            return np.zeros((len(plan.pos), 4))
        steps = np.diff(np.asarray(plan.t, dtype=float), prepend=plan.t[0])
        sweep = sweep_cut(plan.pos, field_from_map(pile, cfg.soil_density),
                          cfg.bucket_capacity_kg, dt=steps)
        soil = SoilFigures(density=cfg.soil_density, n_gamma=cfg.soil_n_gamma)
        return soil_efforts(sweep, ik.q, soil, self.kin.fk_batch)

    def _gravity(self, Q: np.ndarray, payload_kg: float) -> np.ndarray:
        zero = np.zeros_like(Q)
        return self.kin.inverse_dynamics_batch(Q, zero, zero, payload_kg)

    # --- clearance --------------------------------------------------------------------------
    def _obstacles(self, load_goal: Optional[LoadGoalState], obstacles: Sequence[Cylinder]):
        """The perceived truck's boxes and the perceived obstacles."""
        out = list(obstacles)
        if load_goal is not None and load_goal.truck is not None:
            x, y, yaw, top = load_goal.truck
            if all(map(math.isfinite, (x, y, yaw, top))):
                out += self.truck_geometry.boxes(x, y, yaw, top)
        return out

    def _keep_clear(self, path: Plan, joints: np.ndarray, around, primitive: str) -> Verdict:
        """The path kept clear of `around` (avoid.keep_clear), with this planner's IK."""
        cfg = self.config.avoid
        near = cfg.clearance + 0.3

        def check(q, between):
            return self.collision.clearance(q, around, near=near, between=between)

        def solve(task, seed):
            ik = self.kin.ik_trajectory(task, None, seed)
            return ik.q if ik.success else None
        return keep_clear(path, joints, check, solve, cfg, primitive)

    def _tolerances(self) -> np.ndarray:
        # pos_tol bounds the Euclidean x, y, z error: each axis gets pos_tol / sqrt(3).
        cfg = self.config
        return np.array([cfg.pos_tol / math.sqrt(3.0)] * 3 + [cfg.q_tol])

    def _dmp_path(self, dmp: DMP, primitive: str, x0: np.ndarray, g: np.ndarray, tau: float,
                  dt: float, blend_time: float):
        """(plan, None) for the DMP's plan to g at rest with its finishing blend, or (None,
        the PlanResult that refuses it)."""
        cfg = self.config
        try:
            plan = dmp.plan(x0, g, tau=tau, dt=dt, pos_tol=self._tolerances(),
                            vel_tol=cfg.vel_tol, max_duration=cfg.max_duration_factor * tau,
                            earliest=cfg.earliest if cfg.finish_time > 0.0 else 1.0)
        except ValueError as exc:
            return None, PlanResult(False, f'planning {primitive} failed: {exc}', primitive, g)
        if not plan.reached:
            return None, PlanResult(False, f'{primitive} did not reach the goal within '
                                    f'{cfg.max_duration_factor * tau:.1f} s; final error '
                                    f'{np.round(plan.final_error, 4).tolist()}', primitive, g)
        if cfg.finish_time > 0.0:
            plan = finish(plan, blend_time)
        return plan, None

    def _reach(self, plan: Plan, seed: Optional[np.ndarray], primitive: str, g: np.ndarray,
               velocities: bool, bend_into: bool = True):
        """(IK of every point, None, the plan, ''), or, when points inside the plan are out of
        reach, the plan bent back into it (avoid.into_reach) with what was done, or (None, the
        PlanResult naming the first bad point, the plan, '')."""
        seed = seed if seed is not None else self.kin.nominal
        ik = self.kin.ik_trajectory(plan.pos, plan.vel if velocities else None, seed)
        if ik.success:
            return ik, None, plan, ''
        why = ''
        if bend_into:
            def solve(task, q0):
                sol = self.kin.ik_trajectory(task, None, q0)
                return sol.q if sol.success else None
            bent, _, label = into_reach(plan, ~np.isfinite(ik.q[:, 0]), solve, seed,
                                        self.config.avoid)
            if bent is not None:
                again = self.kin.ik_trajectory(bent.pos, bent.vel if velocities else None, seed)
                if again.success:
                    return again, None, bent, label
            why = f'; {label}'
        t_bad = plan.t[ik.bad_index] if ik.bad_index >= 0 else float('nan')
        return None, PlanResult(False, f"the plan leaves the machine's reach or joint limits "
                                f'at t = {t_bad:.2f} s (point {ik.bad_index}): {ik.reason}{why}',
                                primitive, g, plan), plan, ''

    def _rows(self, s: np.ndarray, Qs: np.ndarray, Qss: np.ndarray, effort, margins: bool):
        """The limits' rows along a joint path at the points s (timing.joint_constraints), with
        the config's margins or none."""
        kin, cfg = self.kin, self.config
        speed = cfg.speed_margin if margins else 1.0
        # The damping's torque goes with sdot, not sdot^2: reserve the most it can take.
        reserve = kin.damping * kin.velocity_limit * speed
        return joint_constraints(s, Qs, Qss, kin.velocity_limit, kin.acceleration_limit,
                                 effort, kin.effort_limit, kin.joint_names, speed_margin=speed,
                                 effort_margin=cfg.effort_margin if margins else 1.0,
                                 effort_reserve=reserve, path_speed=cfg.path_speed,
                                 path_acceleration=cfg.path_acceleration)

    def _grid(self, n: int, dt: float, blend: float) -> Tuple[np.ndarray, np.ndarray]:
        """Indices of TOPP-RA's grid among n path samples dt apart, and of a sample inside each
        segment (-1: none): about every timing_grid [s], and every sample over the finishing
        blend (blend [s]), whose end curves fastest."""
        cfg = self.config
        step = max(1, int(round(cfg.timing_grid / dt)))
        tail = int(math.ceil(blend * cfg.timing_tail / dt))
        idx = np.union1d(np.arange(0, n, step), np.arange(max(0, n - 1 - tail), n))
        inner = (idx[:-1] + idx[1:]) // 2
        return idx, np.where(inner > idx[:-1], inner, -1)

    def _path_timing(self, path: Plan, Q: np.ndarray, payload_kg: float, blend: float):
        """(grid, dq/ds at the grid, timed, bound): TOPP-RA of the joint path Q that solves the
        evenly sampled path (its parameter s = path.t), with the config's margins and without,
        the limits held at the grid and at a sample inside each of its segments. dq/ds and
        d2q/ds2 come from the path's own rates (J^-1 v, J^-1 (a - Jdot qd)), exact (second
        differences of the samples are several % off: the DMP has 100 kernels)."""
        idx, inner = self._grid(len(path.t), float(path.t[1] - path.t[0]), blend)
        has = inner >= 0
        pts = np.concatenate((idx, inner[has]))
        Qp = np.ascontiguousarray(Q[pts])
        Qsp, Qssp = self.kin.joint_rates(Qp, path.vel[pts], path.acc[pts])
        effort = self.kin.path_dynamics(Qp, Qsp, Qssp, payload_kg)
        n = len(idx)
        sets = []
        for margins in (True, False):
            rows = self._rows(path.t[pts], Qsp, Qssp, effort, margins)
            # Segments without an inner sample get rows that hold for anything.
            m = rows.A.shape[1]
            mid = Constraints(0.5 * (path.t[idx[:-1]] + path.t[idx[1:]]), np.zeros((n - 1, m)),
                              np.zeros((n - 1, m)), np.full((n - 1, m), -np.inf),
                              np.full((n - 1, m), np.inf), np.full(n - 1, np.inf), rows.names)
            mid.s[has] = path.t[inner[has]]
            for name in ('A', 'B', 'lo', 'hi', 'x_cap'):
                getattr(mid, name)[has] = getattr(rows, name)[n:]
            sets.append((_take(rows, slice(0, n)), mid))
        (grid, mid), (free, free_mid) = sets
        out = parameterize_each(grid, mid, [Limits(free.lo, free.hi, free.x_cap, free_mid.lo,
                                                   free_mid.hi, free_mid.x_cap)])
        return idx, Qsp[:n], out[0], out[1]

    def _plan_optimal(self, dmp: DMP, primitive: str, x0: np.ndarray, g: np.ndarray,
                      seed: Optional[np.ndarray], time_scale: float,
                      payload_kg: float, around=(), truck=None) -> PlanResult:
        """The DMP's path at the demonstration's tau, re-timed by TOPP-RA (see the module)."""
        cfg = self.config
        tau = dmp.tau * cfg.tau_scale
        h = min(cfg.path_dt, tau / 10.0)
        path, refused = self._dmp_path(dmp, primitive, x0, g, tau, h,
                                       cfg.optimal_finish_time)
        if refused:
            return refused
        path, held = self._hold(path, primitive, payload_kg, truck)
        ik, refused, path, into = self._reach(path, seed, primitive, g, velocities=False)
        if refused:
            return refused
        clear = self._keep_clear(path, ik.q, around, primitive)
        clear = _with_reach_bend(clear, into)
        if clear.path is None:
            return PlanResult(False, clear.message, primitive, g, path, clearance=clear.clearance,
                              obstacle=clear.obstacle)
        path, Q = clear.path, clear.joints
        idx, Qsg, timed, bound = self._path_timing(path, Q, payload_kg,
                                                   cfg.optimal_finish_time)
        if not timed.success:
            return PlanResult(False, f'{primitive} cannot be timed within the limits with '
                              f'{payload_kg:g} kg in the bucket: {timed.message}', primitive, g,
                              path)
        W = cfg.timing_smoothing
        T = (timed.duration + W) * time_scale
        # Evenly spaced, at most dt apart, the last at T (no short last step).
        times = np.linspace(0.0, T, int(math.ceil(T / cfg.dt - 1e-9)) + 1)
        sv, sd, sdd = smooth(timed, times / time_scale, W)
        sd, sdd = sd / time_scale, sdd / (time_scale * time_scale)
        pos, dpos, ddpos = _hermite(path, sv)
        plan = Plan(t=times, pos=pos, vel=dpos * sd[:, None],
                    acc=ddpos * (sd * sd)[:, None] + dpos * sdd[:, None], reached=True,
                    overshoot=path.overshoot, x0=path.x0, g=path.g, tau=path.tau)
        plan.pos[-1] = path.pos[-1]
        plan.vel[-1] = 0.0
        ratio = float(np.max(np.abs(Qsg) * np.sqrt(timed.x)[:, None] / time_scale
                             / self.kin.velocity_limit))
        over = T / bound.duration if bound.success else math.nan
        slower = f', slowed down {time_scale:g}x' if time_scale > 1.0 else ''
        return PlanResult(True, f'planned {primitive} with the optimal timing{slower}: '
                          f'{len(plan.t)} points over {T:.2f} s, {over:.3f}x the '
                          f'{bound.duration:.2f} s that the limits allow along this path, to '
                          f'{np.round(g, 3).tolist()}, final error '
                          f'{1000 * np.linalg.norm(path.final_error[:3]):.2f} mm; '
                          f'{held}{_clear_note(clear)}', primitive, g, plan, ratio, 'optimal', T,
                          bound.duration, clear.clearance, clear.obstacle, clear.bend)

    def _plan_within_limits(self, dmp: DMP, primitive: str, x0: np.ndarray, g: np.ndarray,
                            seed: Optional[np.ndarray], time_scale: float = 1.0,
                            payload_kg: float = 0.0, around=(), truck=None) -> PlanResult:
        """The demonstration's timing: tau stretched until the speeds and efforts fit."""
        cfg = self.config
        asked = dmp.tau * cfg.tau_scale * time_scale
        tau = asked
        ratio = effort = 0.0
        plan = None
        for _ in range(6):
            plan, refused = self._dmp_path(dmp, primitive, x0, g, tau, cfg.dt,
                                           cfg.finish_time * tau / asked)
            if refused:
                return refused
            plan, held = self._hold(plan, primitive, payload_kg, truck, tau / asked)
            # Slowed down, the blend is stretched with the rest of the plan.
            blend = int(round(cfg.finish_time * tau / asked / cfg.dt)) + 1 \
                if cfg.finish_time > 0.0 else 0
            ik, refused, plan, into = self._reach(plan, seed, primitive, g, velocities=True)
            if refused:
                return refused
            clear = self._keep_clear(plan, ik.q, around, primitive)
            clear = _with_reach_bend(clear, into)
            if clear.path is None:
                return PlanResult(False, clear.message, primitive, g, plan,
                                  clearance=clear.clearance, obstacle=clear.obstacle)
            if clear.bend:
                plan = clear.path
                ik, refused, plan, _ = self._reach(plan, seed, primitive, g, velocities=True,
                                                   bend_into=False)
                if refused:
                    return refused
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
                bound = self._bound(plan, ik.q, payload_kg)
                T = float(plan.t[-1])
                return PlanResult(True, f'planned {primitive}: {len(plan.t)} points over '
                                  f'{T:.2f} s ({T / bound:.3f}x the {bound:.2f} s that the '
                                  'limits allow along this path) to '
                                  f'{np.round(g, 3).tolist()}, final error '
                                  f'{1000 * np.linalg.norm(plan.final_error[:3]):.2f} mm'
                                  f'{note}; {held}{_clear_note(clear)}', primitive, g, plan,
                                  ratio, 'demonstration', T, bound, clear.clearance,
                                  clear.obstacle, clear.bend)
            tau *= ratio / cfg.speed_margin * 1.02
        return PlanResult(False, f'{primitive} exceeds the joint speed or effort limits (speed '
                          f'{ratio:.2f}x, effort {effort:.2f}x of the limits) even slowed down; '
                          'check the demonstration.', primitive, g, plan, ratio)

    def _bound(self, plan: Plan, Q: np.ndarray, payload_kg: float) -> float:
        """[s] the least time the limits allow along a demonstration-timed plan's path."""
        return self._path_timing(plan, Q, payload_kg, self.config.finish_time)[-1].duration

    def _effort_ratio(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray,
                      payload_kg: float, blend: int = 0) -> float:
        """Highest |tau| / effort limit of the rigid-body efforts the plan needs (RNEA), with
        payload_kg [kg] in the bucket: every effort_stride-th point, and each of the last blend
        points (the finishing blend: short, so its peak would fall between the others)."""
        cfg = self.config
        qdd = np.gradient(qd, t, axis=0)
        n = len(t)
        points = np.array(sorted(set(range(0, n, max(1, cfg.effort_stride)))
                                 | set(range(max(0, n - blend), n))))
        tau = self.kin.inverse_dynamics_batch(np.ascontiguousarray(q[points]),
                                              np.ascontiguousarray(qd[points]),
                                              np.ascontiguousarray(qdd[points]),
                                              payload_kg=payload_kg, include_damping=True)
        return float(np.max(np.abs(tau) / self.kin.effort_limit))


def _with_reach_bend(clear: Verdict, into: str) -> Verdict:
    """The verdict, with the bend into reach (if any) before its own in `bend` and message."""
    if not into or clear.path is None:
        return clear
    return replace(clear, bend=', '.join(b for b in (into.split(' from ')[0], clear.bend) if b),
                   message=f'bent {into}; {clear.message}')


def _clear_note(clear: Verdict) -> str:
    if not math.isfinite(clear.clearance):
        return 'nothing perceived near its path' + (f' ({clear.message})' if clear.bend else '')
    if clear.bend:
        return clear.message
    return f'{clear.clearance:.2f} m from {clear.obstacle} at the least'


def _take(rows: Constraints, part) -> Constraints:
    """The rows of some of the points (a slice)."""
    return Constraints(rows.s[part], rows.A[part], rows.B[part], rows.lo[part], rows.hi[part],
                       rows.x_cap[part], rows.names)


def _hermite(path: Plan, s: np.ndarray):
    """Position, d/ds and d2/ds2 of an evenly sampled path at the parameters s: cubic Hermite
    on the samples' positions and rates, the second derivative interpolated linearly."""
    h = float(path.t[1] - path.t[0])
    n = len(path.t)
    f = np.clip(s / h, 0.0, n - 1.0)
    j = np.minimum(f.astype(int), n - 2)
    r = (f - j)[:, None]
    p0, p1 = path.pos[j], path.pos[j + 1]
    m0, m1 = path.vel[j] * h, path.vel[j + 1] * h
    r2, r3 = r * r, r * r * r
    pos = (2 * r3 - 3 * r2 + 1) * p0 + (r3 - 2 * r2 + r) * m0 + (-2 * r3 + 3 * r2) * p1 \
        + (r3 - r2) * m1
    dpos = ((6 * r2 - 6 * r) * p0 + (3 * r2 - 4 * r + 1) * m0 + (6 * r - 6 * r2) * p1
            + (3 * r2 - 2 * r) * m1) / h
    ddpos = (1.0 - r) * path.acc[j] + r * path.acc[j + 1]
    return pos, dpos, ddpos
