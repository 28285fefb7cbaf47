"""What a truck load achieved, from what was recorded during it (no rclpy).

All times are sim time [s]; positions in base_link [m]; q [rad].
"""
from dataclasses import asdict, dataclass, field
import math
from typing import Dict, List, Optional, Sequence

import numpy as np


@dataclass
class Thresholds:
    """When a load counts as a success."""

    min_delivered: float = 0.90      # share of the payload that ends in the bed
    max_spilled: float = 0.05        # share that ends at rest outside the bucket and the bed
    min_clearance: float = 0.0       # [m] least bucket-truck distance (0: no contact)
    max_contacts: int = 0            # MuJoCo contacts between the machine and the truck
    max_final_error: float = 0.05    # [m] pivot error at the end of the load motion


@dataclass
class LoadMetrics:
    """The figures of one load, and why it failed if it did."""

    success: bool = False
    failed_step: str = ''            # perception | planning | control | payload | clearance
    reasons: List[str] = field(default_factory=list)
    primitive: str = ''
    side: str = ''
    truck_true: Sequence[float] = (math.nan, math.nan, math.nan)       # x, y [m], yaw [rad]
    truck_estimate: Sequence[float] = (math.nan, math.nan, math.nan)
    goal: Sequence[float] = (math.nan,) * 4
    cycle_time_s: float = math.nan    # [s] sim time from the load's start to the return's end
    cycle_bound_s: float = math.nan   # [s] the least time the limits allow for the load and the
    # return along their planned paths (plan_load's duration_bound), plus the dump dwell
    load_time: float = math.nan       # [s] the load motion alone
    tracking_rms: float = math.nan    # [m] pivot RMS against the plan, both motions
    tracking_max: float = math.nan    # [m]
    pitch_rms: float = math.nan       # [rad]
    final_error: float = math.nan     # [m] pivot to goal at the end of the load motion
    delivered: float = math.nan       # share of the payload in the bed at the end
    spilled: float = math.nan         # share spilled
    least_clearance: float = math.nan  # [m] bucket to truck
    least_arm_clearance: float = math.nan  # [m] boom or stick to truck
    max_contacts: int = 0
    least_obstacle_clearance: float = math.inf  # [m] machine to any placed obstacle (sim's)
    obstacle_contacts: int = 0        # MuJoCo contacts between the machine and any obstacle
    protective_stops: int = 0         # motions the protective field stopped (the feedback's)
    task: Dict = field(default_factory=dict)  # the LoadTruck result: the autonomy's own figures

    def to_dict(self) -> Dict:
        d = asdict(self)
        for key in ('truck_true', 'truck_estimate', 'goal'):
            d[key] = [float(v) for v in d[key]]
        return d


def tracking(plan_start: float, plan_t: np.ndarray, plan_pos: np.ndarray,
             times: np.ndarray, task: np.ndarray) -> Dict[str, float]:
    """Compare measured task poses with the plan at the same sim times.

    plan_start [s]: sim time of the plan's t = 0; plan_t (N,), plan_pos (N, 4); times (M,),
    task (M, 4) measured by FK of the joint states. Only samples within the plan's span count.
    """
    rel = np.asarray(times) - plan_start
    inside = (rel >= 0.0) & (rel <= plan_t[-1])
    if not np.any(inside):
        return {'rms': math.nan, 'max': math.nan, 'pitch_rms': math.nan, 'n': 0}
    ref = np.column_stack([np.interp(rel[inside], plan_t, plan_pos[:, k]) for k in range(4)])
    err = task[inside] - ref
    dist = np.linalg.norm(err[:, :3], axis=1)
    return {'rms': float(np.sqrt(np.mean(dist ** 2))), 'max': float(dist.max()),
            'pitch_rms': float(np.sqrt(np.mean(err[:, 3] ** 2))), 'n': int(inside.sum())}


def judge(m: LoadMetrics, th: Thresholds) -> LoadMetrics:
    """Set success and the failing step from the figures, in the order the steps run."""
    checks = [
        ('control', not (m.final_error <= th.max_final_error),
         f'the pivot ended {m.final_error * 100:.1f} cm from the goal '
         f'(limit {th.max_final_error * 100:.1f} cm)'),
        ('clearance', not (m.max_contacts <= th.max_contacts),
         f'{m.max_contacts} contacts between the machine and the truck'),
        ('clearance', not (m.obstacle_contacts <= th.max_contacts),
         f'{m.obstacle_contacts} contacts between the machine and an obstacle'),
        ('clearance', not (m.least_clearance >= th.min_clearance),
         f'the bucket came within {m.least_clearance:.3f} m of the truck '
         f'(limit {th.min_clearance:.3f} m)'),
        ('payload', not (m.delivered >= th.min_delivered),
         f'{m.delivered * 100:.1f} % delivered (at least {th.min_delivered * 100:.0f} %)'),
        ('payload', not (m.spilled <= th.max_spilled),
         f'{m.spilled * 100:.1f} % spilled (at most {th.max_spilled * 100:.0f} %)'),
    ]
    for step, failed, why in checks:
        if failed:
            m.reasons.append(why)
            m.failed_step = m.failed_step or step
    m.success = not m.reasons
    return m


def summarize(values: Sequence[float]) -> Dict[str, float]:
    """Median, 5th and 95th percentile, min and max of the finite values."""
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    if v.size == 0:
        return {'n': 0, 'median': math.nan, 'p5': math.nan, 'p95': math.nan,
                'min': math.nan, 'max': math.nan}
    return {'n': int(v.size), 'median': float(np.median(v)), 'p5': float(np.percentile(v, 5)),
            'p95': float(np.percentile(v, 95)), 'min': float(v.min()), 'max': float(v.max())}


def yaw_of(qw: float, qz: float) -> float:
    return 2.0 * math.atan2(qz, qw)


def wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def pose_error(true: Sequence[float], estimate: Optional[Sequence[float]]) -> Dict[str, float]:
    """Position [m] and yaw [rad] error of a truck estimate (x, y, yaw)."""
    if estimate is None or not all(map(math.isfinite, estimate)):
        return {'position': math.nan, 'yaw': math.nan}
    return {'position': math.hypot(true[0] - estimate[0], true[1] - estimate[1]),
            'yaw': abs(wrap(true[2] - estimate[2]))}
