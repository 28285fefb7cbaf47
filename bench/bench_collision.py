#!/usr/bin/env python3
"""The planner's clearance check of a load's path against the truck: ours and MuJoCo's own.

    python bench/bench_collision.py [--repeat 20]

The path: load_left (learned from bags/demo_load_left) from the simulator's start pose to the
dump goal over the truck of evaluate.sh 8 --single-pass --seed 20261217's load 4 (the one that
touched the cab), sampled every 0.04 s of the DMP's time as the planner samples it (about
130 samples), and its IK. Timed, interleaved, in this process:

- ours: excavator_description.collision.MachineCollision.clearance (the sphere cover, the broad
  phases, and the bound between samples), as the planner calls it (near 0.45 m);
- peer: MuJoCo's mj_geomDistance between every machine geom and every truck geom at every
  sample (mj_kinematics per sample), the exact distance, no bound between samples.

Both give the least clearance; the table says how far apart they are.
"""
import argparse
from pathlib import Path
import tempfile
import time

from excavator_description import paths
from excavator_description.collision import MachineCollision, TruckGeometry
from excavator_description.kinematics import ExcavatorKinematics, JOINT_NAMES
from excavator_dmp_planner.planner import Planner
import mujoco
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
TRUCK = (1.7262932466508218, 5.070004272870537, -0.1758868748458169)
GOAL = np.array([1.597718146346803, 4.698906102490303, 4.758440889997706, 0.6])
START = np.array([0.0, -0.60, 1.50, 2.20])


def mujoco_clearance(m, d, Q, machine, truck_geoms):
    least = np.inf
    for q in Q:
        for name, v in zip(JOINT_NAMES, q):
            d.qpos[m.joint(name).qposadr[0]] = v
        mujoco.mj_kinematics(m, d)
        least = min(least, min(mujoco.mj_geomDistance(m, d, a, b, 1.0, None)
                               for a in machine for b in truck_geoms))
    return least


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--repeat', type=int, default=20)
    args = ap.parse_args()
    kin = ExcavatorKinematics()
    planner = Planner(tempfile.mkdtemp(prefix='bench_collision_'), kinematics=kin)
    learned = planner.learn(str(ROOT / 'bags' / 'demo_load_left'), 'load_left')
    assert learned.success, learned.message
    dmp = planner.primitives['load_left']
    path, _ = planner._dmp_path(dmp, 'load_left', kin.fk(START), GOAL, dmp.tau, 0.04, 0.5)
    Q = kin.ik_trajectory(path.pos, None, START).q
    mc = MachineCollision()
    boxes = TruckGeometry().boxes(*TRUCK)
    m = mujoco.MjModel.from_xml_path(str(paths.scene_path()))
    d = mujoco.MjData(m)
    mid = m.body('truck').mocapid[0]
    d.mocap_pos[mid] = [TRUCK[0], TRUCK[1], 0.0]
    d.mocap_quat[mid] = [np.cos(TRUCK[2] / 2), 0.0, 0.0, np.sin(TRUCK[2] / 2)]
    machine = [g for g in range(m.ngeom) if m.geom(g).name in mc.geom_names]
    truck_geoms = [g for g in range(m.ngeom) if m.body(m.geom_bodyid[g]).name == 'truck']
    ours, peer = [], []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        a = mc.clearance(Q, boxes, near=0.45)
        ours.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        b = mujoco_clearance(m, d, Q, machine, truck_geoms)
        peer.append(time.perf_counter() - t0)
    print(f'{len(Q)} samples, the truck as {len(boxes)} boxes; {len(mc.radii)} spheres')
    print('| check | p50 [ms] | p99 [ms] | least clearance [m] |')
    print('|---|---:|---:|---:|')
    for name, t, v in (('ours (sphere cover, bound between samples)', ours, a.distance),
                       ("MuJoCo's mj_geomDistance, every pair, at the samples", peer, b)):
        print(f'| {name} | {1e3 * np.percentile(t, 50):.2f} | {1e3 * np.percentile(t, 99):.2f}'
              f' | {v:.3f} |')
    print(f'ours at the samples only (no bound between them): '
          f'{mc.clearance(Q, boxes, near=0.45, between=False).distance:.3f} m')


if __name__ == '__main__':
    main()
