#!/usr/bin/env python3
"""Real-time factor of the physics with the soil pile, against the payload without it.

    python bench/bench_soil.py [--repeat N]

Rows, each stepped in this process (MuJoCo, 2 ms steps) under the same joint PD with gravity
compensation:
1. the pile at rest under the brakes (the site sleeps after 0.1 s, as without soil);
2. a whole pass with the pile: into the pile's face, a drag that fills the bucket, a curl, the
   lift, a swing of about 90 deg over the bed, the dump and 2 s for the load to settle and merge
   into the bed's height field (150 particles, those not in use parked);
3. the same pass with the bed already holding 18 t (the height field: the cost must not grow as
   the truck fills);
4. the peer: the scene without soil, its bucket filled with 100 particles at reset, the same
   swing, dump and settling from the same carry pose (the payload of the single-pass job);
5. the pass of row 2 with every sensor, in this one thread: the three lasers at 40 Hz of sim
   time (marched over the soil, as sim_node does), the cab's stereo pair at 2 Hz and the boom's
   at 1 Hz (start_sim.sh --pile's rates; 640x480, the soil's height fields uploaded before each
   render, as stereo_node does). The simulator runs the pairs in a process of their own (
   stereo_node) beside the physics: one thread is the upper bound of its cost.
Also the share of a step that the soil's own Python (SoilSim.step) takes in row 2, and the
cost of one laser scan (1081 beams) over the pile: MuJoCo's ray cast against the height fields
against the soil marched by SoilSim.ray_hits (what the lasers do), and the scan without soil.
"""
import argparse
import math
import os
from pathlib import Path
import platform
import statistics
import sys
import time
from typing import Tuple

from excavator_description.kinematics import ExcavatorKinematics
from excavator_sim.scene import Scene, SceneConfig
from excavator_sim.soil import SoilConfig
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / 'ros2_ws' / 'src' / 'excavator_sim' / 'test'))
import test_scene_soil as digs  # noqa: E402  the tests' dig waypoints and PD drive

KIN = ExcavatorKinematics()
CARRY = np.array([0.9, 5.4, 4.6, 2.9])
DUMP = np.array([0.9, 5.4, 4.6, 0.4])


def soil_scene() -> Scene:
    # The tests' 30 t pile, which their dig waypoints were written for (the graph's default is
    # 45 t: the same field of cells, so the same cost a step).
    return Scene(SceneConfig(n_particles=150, fill=False,
                             soil=SoilConfig(pile_xy=digs.PILE, pile_half_size=4.5,
                                             pile_mass=digs.PILE_KG)))


def dig_and_swing(scene: Scene, after_step) -> Tuple[float, float]:
    """(sim seconds, wall seconds) of one pass from the scene as it is (dig, swing, dump,
    settle), with after_step() called after every soil step (SoilSim.step wrapped)."""
    step = scene.soil.step
    wrapped = vars(scene.soil).get('step')   # a wrapper already there (pass_with_soil's timer)

    def stepped():
        step()
        after_step()
    scene.soil.step = stepped
    try:
        t0, w0 = scene.time, time.perf_counter()
        q = digs._dig(scene, KIN, 0.0, reset=False)
        swing(scene, q)
        return scene.time - t0, time.perf_counter() - w0
    finally:
        if wrapped is None:
            del scene.soil.step
        else:
            scene.soil.step = wrapped


def pass_with_soil(scene: Scene, bed_kg: float = 0.0):
    """(sim seconds, wall seconds, soil step seconds, kg dumped into the bed) of one pass."""
    scene.reset()
    if bed_kg:
        scene.soil.bed.mass[:] = bed_kg / scene.soil.bed.mass.size
        scene.soil.total += bed_kg
        scene.soil._upload()
    spent = [0.0]
    step = scene.soil.step

    def timed():   # the soil step's own time: the step timed, then nothing after it
        t0 = time.perf_counter()
        step()
        spent[0] += time.perf_counter() - t0
    scene.soil.step = timed
    try:
        sim, wall = dig_and_swing(scene, lambda: None)
    finally:
        del scene.soil.step
    st = scene.soil.status()
    return sim, wall, spent[0], st['truck'] - bed_kg


class Sensors:
    """Every sensor of the simulator with the pile at its rate in sim time, run after each
    soil step (bench only: wrapped round SoilSim.step)."""

    def __init__(self, scene: Scene, laser_hz: float = 40.0, cab_hz: float = 2.0,
                 boom_hz: float = 1.0):
        from excavator_sim.sensors import PlanarLaser, StereoRig
        self.scene = scene
        self.lasers = [PlanarLaser(scene.model, f'laser_{n}') for n in ('upper', 'lower', 'low')]
        for laser in self.lasers:
            laser.surfaces = scene.soil.ray_hits
        self.cab = StereoRig(scene.model)
        self.boom = StereoRig(scene.model, left='boom_stereo_left', right='boom_stereo_right',
                              renderer=self.cab.renderer)
        self.periods = {'laser': 1.0 / laser_hz, 'cab': 1.0 / cab_hz, 'boom': 1.0 / boom_hz}
        self.last = {k: -math.inf for k in self.periods}
        self.counts = {k: 0 for k in self.periods}
        self.spent = 0.0

    def after_step(self) -> None:
        t = self.scene.time
        due = [k for k, p in self.periods.items() if t - self.last[k] >= p - 1e-9]
        if not due:
            return
        w0 = time.perf_counter()
        for k in due:
            self.last[k] = t
            self.counts[k] += 1
            if k == 'laser':
                for laser in self.lasers:
                    laser.scan(self.scene.data)
            else:
                (self.cab if k == 'cab' else self.boom).render(self.scene.data,
                                                               upload_hfields=True)
        self.spent += time.perf_counter() - w0


def pass_with_sensors(scene: Scene, sensors: Sensors):
    """(sim seconds, wall seconds, sensor seconds) of the pass of pass_with_soil with every
    sensor at its rate."""
    scene.reset()
    sensors.spent = 0.0
    sensors.last = {k: -math.inf for k in sensors.periods}
    sim, wall = dig_and_swing(scene, sensors.after_step)
    return sim, wall, sensors.spent


def swing(scene: Scene, q) -> None:
    carry = KIN.ik(CARRY, q).q
    dump = KIN.ik(DUMP, carry).q
    digs._drive(scene, q, carry, 4.0)
    digs._drive(scene, carry, dump, 2.0)
    digs._drive(scene, dump, dump, 2.0)


def pass_without_soil(scene: Scene):
    scene.reset()
    t0, w0 = scene.time, time.perf_counter()
    start = KIN.ik(np.array([*digs._radial(scene, 6.3)[:2], 3.0, 3.1]), scene.joint_state()[0])
    digs._drive(scene, scene.joint_state()[0], start.q, 2.0)
    swing(scene, start.q)
    return scene.time - t0, time.perf_counter() - w0, scene.payload_status()['in_truck']


def at_rest(scene: Scene, seconds: float = 10.0) -> float:
    scene.reset()
    w0 = time.perf_counter()
    scene.step(int(seconds / scene.model.opt.timestep))
    return seconds / (time.perf_counter() - w0)


def figure(values) -> str:
    if len(values) == 1:
        return f'{values[0]:.1f}x'
    return f'{statistics.median(values):.1f}x ({min(values):.1f} to {max(values):.1f})'


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--repeat', type=int, default=3, help='runs of each row (interleaved)')
    ns = ap.parse_args()
    print(f'machine: {platform.machine()}, {os.cpu_count()} cores, Python '
          f'{platform.python_version()}, MuJoCo {__import__("mujoco").__version__}')
    soil, plain = soil_scene(), Scene(SceneConfig(n_particles=100))
    rows = {k: [] for k in ('rest', 'pass', 'full', 'peer', 'sensors')}
    share, dumped, dumped_full, peer_in, sensor_share = [], [], [], [], []
    sensors = Sensors(soil)
    for _ in range(max(1, ns.repeat)):
        rows['rest'].append(at_rest(soil))
        sim, wall, spent, kg = pass_with_soil(soil)
        rows['pass'].append(sim / wall)
        share.append(spent / wall)
        dumped.append(kg)
        sim, wall, _, kg = pass_with_soil(soil, bed_kg=18000.0)
        rows['full'].append(sim / wall)
        dumped_full.append(kg)
        sim, wall, n = pass_without_soil(plain)
        rows['peer'].append(sim / wall)
        peer_in.append(n)
        sim, wall, spent = pass_with_sensors(soil, sensors)
        rows['sensors'].append(sim / wall)
        sensor_share.append(spent / wall)
    print('\n| configuration | real-time factor |\n|---|---:|')
    print(f'| pile at rest, brakes | {figure(rows["rest"])} |')
    print(f'| a pass with the pile: dig, swing, dump, settle (150 particles) | '
          f'{figure(rows["pass"])} |')
    print(f'| the same pass, 18 t already in the bed | {figure(rows["full"])} |')
    print(f'| peer: no soil, 100 particles filled at reset, the same swing, dump, settle | '
          f'{figure(rows["peer"])} |')
    print(f'| the pass with every sensor in one thread: 3 lasers at 40 Hz, the cab pair at 2 Hz, '
          f'the boom pair at 1 Hz | {figure(rows["sensors"])} |')
    print(f"\nsensors' share of that pass's wall time: "
          f'{100 * statistics.median(sensor_share):.1f} % (median); scans and renders over the '
          f'runs: {sensors.counts}')
    print(f'\nsoil step (SoilSim.step) share of the pass wall time: '
          f'{100 * statistics.median(share):.1f} % (median); kg into the bed per pass: '
          f'{statistics.median(dumped):.0f} (empty bed), {statistics.median(dumped_full):.0f} '
          f'(18 t in it); peer particles in the bed: {statistics.median(peer_in):.0f} of 100')
    lasers(soil)
    assert all(math.isfinite(v) for r in rows.values() for v in r)


def lasers(scene: Scene, repeats: int = 20) -> None:
    from excavator_sim.sensors import LaserConfig, PlanarLaser
    scene.reset()
    plain = Scene(SceneConfig(n_particles=100))
    print('\n| one scan, 1081 beams | ray cast (height fields in mj_multiRay) | marched '
          '(SoilSim.ray_hits) | no soil |\n|---|---:|---:|---:|')
    for name in ('laser_low', 'laser_lower', 'laser_upper'):
        times = []
        for sc, march in ((scene, False), (scene, True), (plain, False)):
            laser = PlanarLaser(sc.model, name, LaserConfig(noise_std=0.0))
            if march:
                laser.surfaces = sc.soil.ray_hits
            laser.scan(sc.data)
            t0 = time.perf_counter()
            for _ in range(repeats):
                laser.scan(sc.data)
            times.append((time.perf_counter() - t0) / repeats * 1e3)
        print(f'| {name} | {times[0]:.1f} ms | {times[1]:.1f} ms | {times[2]:.1f} ms |')


if __name__ == '__main__':
    main()
