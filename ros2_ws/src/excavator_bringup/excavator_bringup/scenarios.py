"""Random obstacle scenarios for the obstacle evaluation (no rclpy).

Each load of scripts/evaluate_obstacles.sh gets a random truck (evaluate.random_truck) and one
scenario, placed with /mujoco_sim/set_obstacles after the reset. Bearings are measured from the
machine's x axis, where the arm starts (the bucket at about 7 m out); the swing goes from there
to the truck's bearing. Kinds, drawn in turn:

    pole     1 or 2 poles, radius 0.15 to 0.5 m, height 2 to 6 m, at 4 to 9 m from the swing
             axis, at a bearing within the swing or up to 15 deg beyond either end
    low      1 or 2 low objects, radius 0.3 to 0.8 m, height 1 to 2 m, in the swing
    person   a person (radius 0.3 m, height 1.8 m) walking at 1.4 m/s across the swing, on a
             line at 4.5 to 7.5 m from the axis, crossing the swing's middle bearing 3 to 7 s
             after the load begins (it starts 4.2 to 9.8 m before the crossing)
    blocked  a wall of tall poles (radius 0.5 m, height 8 m, 1.0 m apart: touching) across the
             swing's middle from 3.6 m to 8.1 m out, under the boom and the stick: nothing of
             the arm can pass; the load must be refused or stopped

Nothing is placed on the machine (within 3.1 m of the axis: the tracks' corners and the tail
swing) or on the truck (its footprint grown by 0.5 m); such draws are moved out or dropped.
"""
from dataclasses import dataclass, field
import math
from typing import List, Tuple

import numpy as np

KINDS = ('pole', 'low', 'person', 'blocked')
MACHINE_RADIUS = 3.1                 # [m] nothing nearer the swing axis
TRUCK_HALF = (3.6 + 0.6, 1.2 + 0.5)  # [m] the truck's footprint's half length, width + margin
TRUCK_CENTRE_X = 0.6                 # [m] of that footprint in the truck frame (cab forward)


@dataclass
class Scenario:
    kind: str
    x: List[float] = field(default_factory=list)
    y: List[float] = field(default_factory=list)
    radius: List[float] = field(default_factory=list)
    height: List[float] = field(default_factory=list)
    vx: List[float] = field(default_factory=list)
    vy: List[float] = field(default_factory=list)

    def add(self, x, y, r, h, vx=0.0, vy=0.0) -> None:
        for name, v in zip(('x', 'y', 'radius', 'height', 'vx', 'vy'), (x, y, r, h, vx, vy)):
            getattr(self, name).append(float(v))

    @property
    def count(self) -> int:
        return len(self.x)

    def to_dict(self) -> dict:
        return {'kind': self.kind, 'x': self.x, 'y': self.y, 'radius': self.radius,
                'height': self.height, 'vx': self.vx, 'vy': self.vy}


def on_truck(x: float, y: float, r: float, truck: Tuple[float, float, float]) -> bool:
    """True when a cylinder at (x, y) of radius r [m] stands on the truck's grown footprint."""
    tx, ty, yaw = truck
    c, s = math.cos(yaw), math.sin(yaw)
    lx = c * (x - tx) + s * (y - ty) - TRUCK_CENTRE_X
    ly = -s * (x - tx) + c * (y - ty)
    return abs(lx) < TRUCK_HALF[0] + r and abs(ly) < TRUCK_HALF[1] + r


def _free(x: float, y: float, r: float, truck) -> bool:
    return math.hypot(x, y) - r >= MACHINE_RADIUS and not on_truck(x, y, r, truck)


def draw(rng: np.random.Generator, kind: str, truck: Tuple[float, float, float]) -> Scenario:
    """One scenario of a kind for a truck at (x, y, yaw) [m, m, rad] in base_link."""
    if kind not in KINDS:
        raise ValueError(f'kind must be one of {", ".join(KINDS)}, got {kind!r}')
    end = math.atan2(truck[1], truck[0])       # the truck's bearing; the swing starts at 0
    lo, hi = min(0.0, end), max(0.0, end)
    mid = 0.5 * end
    sc = Scenario(kind)
    if kind in ('pole', 'low'):
        for _ in range(int(rng.integers(1, 3))):
            for _ in range(20):                      # a free spot, or none
                if kind == 'pole':
                    r, h, dist = rng.uniform(0.15, 0.5), rng.uniform(2.0, 6.0), \
                        rng.uniform(4.0, 9.0)
                    bearing = rng.uniform(lo - math.radians(15), hi + math.radians(15))
                else:
                    r, h, dist = rng.uniform(0.3, 0.8), rng.uniform(1.0, 2.0), \
                        rng.uniform(4.0, 8.0)
                    bearing = rng.uniform(lo, hi)
                x, y = dist * math.cos(bearing), dist * math.sin(bearing)
                if _free(x, y, r, truck):
                    sc.add(x, y, r, h)
                    break
    elif kind == 'person':
        for _ in range(20):
            line = rng.uniform(4.5, 7.5)            # the walk's distance from the axis
            lead = 1.4 * rng.uniform(3.0, 7.0)      # [m] from the start to the crossing
            u = np.array([math.cos(mid), math.sin(mid)])
            t = np.array([-u[1], u[0]]) * rng.choice([-1.0, 1.0])   # the walking direction
            start = line * u - lead * t
            if _free(start[0], start[1], 0.3, truck):
                sc.add(start[0], start[1], 0.3, 1.8, 1.4 * t[0], 1.4 * t[1])
                break
    else:
        for dist in np.arange(3.6, 8.0, 1.0):
            x, y = dist * math.cos(mid), dist * math.sin(mid)
            if _free(x, y, 0.5, truck):
                sc.add(x, y, 0.5, 8.0)
    return sc
