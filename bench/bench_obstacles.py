#!/usr/bin/env python3
"""Obstacle extraction: time per laser cycle, beside the truck fit on the same scans.

    python bench/bench_obstacles.py [--cycles N] [--truck-cycles M] [--seed S]

Synthetic scans (excavator_perception.obstacles.cast_scan: both lasers at their mounts in the
model, 270 deg at 0.25 deg, 1 cm noise, the truck's mesh from TruckModel) of a few scenes,
one cycle every 0.05 s of sim time (the estimator's 20 Hz), people walking at 1.4 m/s:

1. `truck only`: the truck beside the machine (x 1, y 6 m), nothing else: the loading pose;
2. `3 poles + 1 person`: the same with poles of 0.15 to 0.5 m at 4 to 10 m and a person;
3. `8 poles + 2 people`;
4. `truck unknown`: scene 2 with no truck pose given, so the truck's points are clustered and
   cut into cylinders too (the worst case: a truck fit that failed, without a prior);
5. `3 poles + 1 person, stereo`: scene 2 with a new stereo cloud every 4th cycle (5 Hz: the
   estimator's stereo rate), 20 000 points (the ground in front, the poles' sides), both
   cameras at their mounts: the heights are looked up in the cycles that get a new cloud.

For each, `ObstacleTracker.update` (selection, clustering, fits, tracking; no stereo) is timed
over every cycle, and the laser truck fit (`TruckFitter.fit`, tracking from its previous
estimate, as the estimator's laser thread runs it) over the first `--truck-cycles` cycles: the
extraction's share of a laser cycle is the ratio of the two. Wall time, this process, one
thread (OMP_NUM_THREADS=1, as scripts/start_perception.sh sets). Prints a markdown table.
"""
import argparse
import math
import os

os.environ.setdefault('OMP_NUM_THREADS', '1')  # before open3d: as start_perception.sh
import platform  # noqa: E402, I100
import time  # noqa: E402

from excavator_perception.machine import MachineModel  # noqa: E402
from excavator_perception.obstacles import CameraView, cast_scan  # noqa: E402
from excavator_perception.obstacles import ObstacleTracker, StereoCloud  # noqa: E402
from excavator_perception.truck import laser_config, TruckFitter  # noqa: E402
from excavator_perception.truck_model import TruckModel  # noqa: E402
import numpy as np  # noqa: E402

Q0 = [0.0, -0.6, 1.5, 2.2]
DT = 0.05
TRUCK = (1.0, 6.0, 0.0)
POLES_3 = [(5.0, -3.0, 0.3), (8.0, 1.5, 0.15), (4.0, -7.0, 0.5)]
POLES_8 = POLES_3 + [(10.0, -2.0, 0.2), (6.5, -5.5, 0.4), (9.0, 4.0, 0.25), (3.5, -2.0, 0.2),
                     (7.0, -9.0, 0.35)]


def people(n, k):
    """n people walking at 1.4 m/s, at cycle k: (x, y, radius, height)."""
    out = []
    for i in range(n):
        heading = math.radians(100.0 + 70.0 * i)
        x0, y0 = (6.0 + 2.0 * i, -6.0 + 3.0 * i)
        s = 1.4 * k * DT
        # Back and forth over 6 m, so that the person stays in view.
        s = s % 12.0
        s = s if s <= 6.0 else 12.0 - s
        out.append((x0 + s * math.cos(heading), y0 + s * math.sin(heading), 0.25, 1.95))
    return out


def scans(eyes, model, poles, n_people, cycles, seed):
    rng = np.random.default_rng(seed)
    out = []
    for k in range(cycles):
        cyl = [(x, y, r, 4.0) for x, y, r in poles] + people(n_people, k)
        beams = [cast_scan(e, cyl, TRUCK, model, angle_min=-0.75 * math.pi,
                           angle_max=0.75 * math.pi, rng=rng, beams=True) for e in eyes]
        out.append(beams)
    return out


def stereo_cloud(machine, poles, seed):
    """A synthetic stereo cloud: the ground in front of the machine, the poles' sides."""
    rng = np.random.default_rng(seed)
    ground = np.column_stack([rng.uniform(2.0, 16.0, 15000), rng.uniform(-8.0, 8.0, 15000),
                              rng.uniform(0.0, 0.3, 15000)])
    sides = []
    for x, y, r in poles:
        a = rng.uniform(0.0, 2.0 * math.pi, 5000 // len(poles))
        sides.append(np.column_stack([x + r * np.cos(a), y + r * np.sin(a),
                                      rng.uniform(0.0, 4.0, len(a))]))
    cams = []
    for side in ('left', 'right'):
        pos, rot = machine.optical_pose(f'stereo_{side}')
        cams.append(CameraView(320.0, 320.0, 320.0, 240.0, 640, 480, pos, rot))
    return np.concatenate([ground] + sides), cams


def pct(values, q):
    return float(np.percentile(np.asarray(values) * 1e3, q))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--cycles', type=int, default=300)
    parser.add_argument('--truck-cycles', type=int, default=100)
    parser.add_argument('--seed', type=int, default=0)
    args = parser.parse_args()
    machine = MachineModel()
    machine.set_joints(Q0)
    eyes = np.array([machine.site_pose(f'laser_{n}')[0] for n in ('upper', 'lower')])
    model = TruckModel()
    scenes = [('truck only', [], 0, True, False), ('3 poles + 1 person', POLES_3, 1, True, False),
              ('8 poles + 2 people', POLES_8, 2, True, False),
              ('truck unknown', POLES_3, 1, False, False),
              ('3 poles + 1 person, stereo', POLES_3, 1, True, True)]
    rows = []
    cloud, cams = stereo_cloud(machine, POLES_3, args.seed)
    for name, poles, n_people, known, with_stereo in scenes:
        data = scans(eyes, model, poles, n_people, args.cycles, args.seed)
        tracker = ObstacleTracker(footprint=model.footprint)
        times, counts, points = [], [], []
        for k, beams in enumerate(data):
            pts = np.concatenate([b.points for b in beams])
            t = 10.0 + k * DT
            # A new cloud every 4th cycle; the tracks look at each cloud once.
            stereo = StereoCloud(10.0 + (k // 4) * 4 * DT, cloud, cams) if with_stereo else None
            t0 = time.perf_counter()
            found = tracker.update(t, pts, eyes, TRUCK if known else None, stereo)
            times.append(time.perf_counter() - t0)
            counts.append(len(found))
            points.append(len(pts))
        fit_times = []
        if known and not with_stereo:
            fitter = TruckFitter(model, laser_config(), 'lasers')
            prior = None
            for k, beams in enumerate(data[:args.truck_cycles]):
                pts = np.concatenate([b.points for b in beams])
                t0 = time.perf_counter()
                est, _ = fitter.fit(pts, [(b.origin, b.height) for b in beams], beams, prior,
                                    10.0 + k * DT)
                fit_times.append(time.perf_counter() - t0)
                prior = est if est is not None else prior
        rows.append((name, int(np.median(points)), int(np.median(counts)), times, fit_times))

    print('## Obstacle extraction (bench/bench_obstacles.py)\n')
    print(f'- machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, '
          f'load average {os.getloadavg()[0]:.1f} at the end; OMP_NUM_THREADS='
          f'{os.environ.get("OMP_NUM_THREADS")}')
    print(f'- {args.cycles} cycles per scene (20 Hz of sim time), truck fit over the first '
          f'{args.truck_cycles}; seed {args.seed}\n')
    print('| scene | laser points | obstacles | extraction p50 [ms] | p99 [ms] | max [ms] | '
          'truck fit p50 [ms] | p99 [ms] | extraction / truck fit (p50) |')
    print('|---|---:|---:|---:|---:|---:|---:|---:|---:|')
    for name, n_pts, n_obs, times, fit_times in rows:
        fit = (f'{pct(fit_times, 50):.1f} | {pct(fit_times, 99):.1f} | '
               f'{pct(times, 50) / pct(fit_times, 50):.2f}') if fit_times else '- | - | -'
        print(f'| {name} | {n_pts} | {n_obs} | {pct(times, 50):.2f} | {pct(times, 99):.2f} | '
              f'{max(times) * 1e3:.2f} | {fit} |')


if __name__ == '__main__':
    main()
