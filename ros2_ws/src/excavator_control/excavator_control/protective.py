"""The protective field: is anything about to enter what the arm will sweep? (no rclpy)

While a plan runs, the arm sweeps a volume. The protective field is that volume over the next
`horizon` seconds of the plan, where horizon = reaction_time (perception's latency and this
check's) + stop_time (the arm's measured stopping time from full swing speed with a full
bucket): what enters it now cannot be avoided by a stop that begins later. Each perceived
obstacle (an upright cylinder) is predicted along its measured ground velocity: the horizon is cut
into `pieces` intervals, and in each the machine's poses of that interval (every `step` of the
plan) are checked against each obstacle grown to cover where it goes during it, plus its speed
times `reaction_time` (it may turn) (excavator_description.collision: the machine's whole
geometry, and the bound between poses). A moving obstacle (faster than `still_speed`: a person,
a vehicle) counts as reaching up to the sky: nothing moving may pass under the suspended bucket,
which may drop material. A still one counts with its height (the plan may lift over it).
Anything closer than the margin trips the field; the reason names the obstacle, the machine's
part and the time to it.

Like nav2_collision_monitor's stop zone, but the zone is the machine's own sweep along its plan,
not a fixed polygon (ISO 17757 asks an autonomous earth-moving machine to stop for a person in
its hazard zone; the zone here is the one its motion makes in its stopping time).
"""
from dataclasses import dataclass
import math
from typing import Optional, Sequence, Tuple

from excavator_description.collision import Cylinder, MachineCollision
import numpy as np

OVERHEAD = 1000.0   # [m] the height a moving obstacle is given: nothing moving under the bucket


@dataclass
class FieldConfig:
    """The protective field. Units: s, m."""

    stop_time: float = 1.0         # [s] from full swing speed with a full bucket to rest under
    # the brakes (measured: docs/SAFETY.md, bench/bench_stop.py)
    reaction_time: float = 0.3     # [s] perception's latency (scan to obstacles) plus this check
    margin: float = 0.1            # [m] least distance between the machine's cover and an
    # obstacle grown by its speed x reaction_time
    step: float = 0.02             # [s] of the plan between the poses checked (the bound
    # between two of them takes half the most a point moves in a step: 3 cm at 3 m/s)
    still_speed: float = 0.2       # [m/s] an obstacle slower than this stands still (the
    # velocity filter's noise): it is not grown for its motion
    clear_time: float = 1.0        # [s] the field must stay clear this long before a stopped
    # load may go on
    pieces: int = 3                # the horizon is checked in this many intervals, each
    # obstacle grown over each to where it goes during it
    stale_time: float = 0.5        # [s] of sim time without perception/obstacles while a plan
    # runs: the field cannot be checked, a protective stop (once the first message was heard)

    def __post_init__(self) -> None:
        for name in ('stop_time', 'reaction_time', 'margin', 'step', 'clear_time',
                     'still_speed', 'stale_time'):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v >= 0.0) or (name == 'step' and v <= 0.0):
                raise ValueError(f'{name} must be finite and >= 0 (step > 0), got {v}')
        if int(self.pieces) < 1:
            raise ValueError(f'pieces must be >= 1, got {self.pieces}')

    @property
    def horizon(self) -> float:
        return self.reaction_time + self.stop_time


@dataclass
class Obstacle:
    """A perceived obstacle: centre (x, y) [m] in base_link, radius [m], height [m], ground
    velocity (vx, vy) [m/s]."""

    name: str
    x: float
    y: float
    radius: float
    height: float
    vx: float = 0.0
    vy: float = 0.0


@dataclass
class Trip:
    """Why the field tripped."""

    obstacle: str
    body: str
    distance: float                  # [m] least clearance found (< margin)
    after: float                     # [s] from now to the pose where it was found

    def sentence(self, margin: float) -> str:
        return (f'protective stop: {self.obstacle} would come within {self.distance:.2f} m of '
                f'the {self.body} (margin {margin:.2f} m) {self.after:.1f} s ahead on the plan')


class ProtectiveField:
    """The check of a plan's coming sweep against the perceived obstacles."""

    def __init__(self, config: Optional[FieldConfig] = None,
                 collision: Optional[MachineCollision] = None):
        self.config = config or FieldConfig()
        self.collision = collision or MachineCollision()

    def check(self, joints_ahead: np.ndarray, times_ahead: np.ndarray,
              obstacles: Sequence[Obstacle]) -> Optional[Trip]:
        """joints_ahead (N, 4) [rad]: the arm's poses at times_ahead (N,) [s from now] (the
        plan's, or the pose it holds); obstacles as perceived now. Returns the Trip of the
        nearest violation, or None when the field is clear."""
        cfg = self.config
        Q = np.atleast_2d(np.asarray(joints_ahead, dtype=float))
        times = np.asarray(times_ahead, dtype=float).reshape(-1)
        if Q.shape != (len(times), 4):
            raise ValueError(f'joints_ahead must be (N, 4) for N times, got {Q.shape} and '
                             f'{times.shape}')
        if not obstacles or len(times) == 0:
            return None
        worst: Optional[Trip] = None
        # The horizon in `pieces` intervals: in each, the machine's poses of that interval
        # against each obstacle grown to cover where it goes during it.
        edges = np.linspace(times[0], times[-1], cfg.pieces + 1)
        for i in range(cfg.pieces):
            sel = (times >= edges[i] - 1e-9) & (times <= edges[i + 1] + 1e-9)
            if not sel.any():
                continue
            t0, t1 = edges[i], edges[i + 1]
            mid = 0.5 * (t0 + t1)
            cyls = []
            for ob in obstacles:
                speed = math.hypot(ob.vx, ob.vy)
                if speed < cfg.still_speed:
                    cyls.append(Cylinder(ob.name, ob.x, ob.y, ob.radius, ob.height))
                    continue
                # Moving (a person, a vehicle): nothing moving may pass under the suspended
                # bucket, whatever its height: it counts as reaching up to the sky.
                grown = ob.radius + speed * (cfg.reaction_time + 0.5 * (t1 - t0))
                cyls.append(Cylinder(ob.name, ob.x + ob.vx * mid, ob.y + ob.vy * mid, grown,
                                     OVERHEAD))
            c = self.collision.clearance(Q[sel], cyls, near=cfg.margin + 0.1)
            if c.distance < cfg.margin and (worst is None or c.distance < worst.distance):
                worst = Trip(c.obstacle, c.body, c.distance, float(times[sel][max(c.index, 0)]))
        return worst


def silence(heard: Optional[float], since: float, now: float, limit: float) -> Optional[str]:
    """Why the field cannot be checked, or None: no perception/obstacles for more than limit
    [s] of sim time, counted from the newest heard [s] (None: never, then nothing is armed:
    a graph without perception has no field) or from `since` [s] (the plan's start), whichever
    is later. A perception that dies mid-swing must stop the arm: the field is blind."""
    if heard is None:
        return None
    age = now - max(heard, since)
    if age <= limit:
        return None
    return (f'protective stop: no perception/obstacles for {age:.2f} s of sim time (limit '
            f'{limit:g} s): the field cannot be checked (is perception running?)')


def poses_ahead(sample, t_now: float, horizon: float, step: float,
                end: float) -> Tuple[np.ndarray, np.ndarray]:
    """The plan's joint poses over [t_now, t_now + horizon] every step [s of plan time], the
    last at the plan's end if that comes first. sample(t) -> joints (4,) [rad] at plan time t.
    Returns (joints (N, 4), times ahead (N,) [s])."""
    stop = min(t_now + horizon, end)
    ts = np.arange(t_now, stop + 1e-9, step)
    if len(ts) == 0 or ts[-1] < stop - 1e-9:
        ts = np.append(ts, stop)
    return np.array([sample(t) for t in ts]), ts - t_now
