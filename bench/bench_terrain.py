#!/usr/bin/env python3
"""The pile map's cost per cloud: the points' update alone against the update with free space;
and the cost of the bucket's sweep (its own volume as free space) per joint state used.

    python bench/bench_terrain.py [--points N ...] [--repeats R] [--seed S]

A synthetic pile (a cone 1.8 m high at 8, -1 m, 30 deg slopes) sampled at N random points, seen
from the cab pair's height (0.5, 0.8, 3.0 m in base_link), into excavator_perception.terrain's
PileMap (the terrain node's: 0.2 m cells over x 3 to 15, y -8 to 6 m): `update` with the
points only, and with their sensor's origin (TerrainMap.carve at the node's defaults: margin
0.4 m, tolerance 0.1 m, 2 rays; at most 100 000 samples a cloud). Wall time, this process,
one thread; the median of R repeats. Prints a markdown table. The cloud is not culled for what
the camera could see (a timing load, not a scene: its rays pass through the cone).

The sweep (the terrain node's, every 0.05 s of sim time): the bucket's pose from the joints
(MachineModel.set_joints and bucket_pose, as the node does) and PileMap.sweep of the bucket's
box, dragged through the cone's face, and held above it; the median per call over 200 calls.
"""
import argparse
import platform
import statistics
import time

from excavator_perception.machine import MachineModel
from excavator_perception.terrain import PileMap
import numpy as np


def cloud(n: int, rng) -> np.ndarray:
    x = rng.uniform(5.0, 11.0, n)
    y = rng.uniform(-4.0, 3.0, n)
    z = np.clip(1.8 - np.tan(np.radians(30.0)) * np.hypot(x - 8.0, y + 1.0), 0.0, 1.8)
    return np.column_stack([x, y, z + rng.normal(0.0, 0.02, n)])


def timed(pile: PileMap, pts: np.ndarray, origin, repeats: int) -> float:
    out = []
    for k in range(repeats):
        t = time.perf_counter()
        pile.update(pts, None, 2.0 + k, origin=origin)
        out.append(time.perf_counter() - t)
    return 1e3 * statistics.median(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--points', type=int, nargs='+', default=[5000, 20000, 60000])
    ap.add_argument('--repeats', type=int, default=9)
    ap.add_argument('--seed', type=int, default=0)
    a = ap.parse_args()
    rng = np.random.default_rng(a.seed)
    print(f'# pile map per cloud ({platform.processor() or platform.machine()}, '
          f'{a.repeats} repeats, median)\n')
    print('| points | update [ms] | update + free space [ms] |')
    print('|---:|---:|---:|')
    for n in a.points:
        pts = cloud(n, rng)
        plain, carving = PileMap(), PileMap()
        for p in (plain, carving):
            p.update(pts, None, 1.0)
        t_plain = timed(plain, pts, None, a.repeats)
        t_carve = timed(carving, pts, (0.5, 0.8, 3.0), a.repeats)
        print(f'| {n} | {t_plain:.1f} | {t_carve:.1f} |')
    sweep_rows(rng)


def per_call(fn, calls: int = 200) -> float:
    """[us] the median of `calls` calls of fn(k)."""
    out = []
    for k in range(calls):
        t = time.perf_counter()
        fn(k)
        out.append(time.perf_counter() - t)
    return 1e6 * statistics.median(out)


def sweep_rows(rng) -> None:
    machine = MachineModel()
    pile = PileMap()
    pile.update(cloud(60000, rng), None, 1.0)
    q = np.array([-0.13, -0.6, 1.6, 1.5])
    pose = per_call(lambda k: (machine.set_joints(q + 1e-4 * k), machine.bucket_pose()))
    level = np.eye(3)
    # Dragged 2 m towards the machine through the face, its bottom 0.3 m under the surface.
    drag = per_call(lambda k: pile.sweep(np.array([7.0 - 0.01 * k, -0.9, 0.6]), level, 2.0))
    above = per_call(lambda k: pile.sweep(np.array([7.0 - 0.01 * k, -0.9, 2.5]), level, 3.0))
    print('\n| the bucket sweep, per joint state used | [us] |')
    print('|---|---:|')
    print(f"| the bucket's pose (MachineModel.set_joints + bucket_pose) | {pose:.0f} |")
    print(f'| PileMap.sweep, the box dragged through the face | {drag:.0f} |')
    print(f'| PileMap.sweep, the box above the pile | {above:.0f} |')


if __name__ == '__main__':
    main()
