#!/usr/bin/env python3
"""Real-time factor of the simulator, three ways, and the cost of each sensor.

    python bench/bench_sim.py [--seconds S] [--skip-graph] [--repeat N] [--baseline SCENE_PY]

1. physics alone: the scene with no payload, stepped in this process;
2. physics with the payload (100 particles), at rest under the brakes and while swinging; at
   rest the site falls asleep after 0.1 s (SceneConfig.sleep_tolerance), so the same at rest
   with sleep off (sleep_tolerance 0) gives the cost of the resting physics itself;
3. the whole simulator from scripts/start_sim.sh --fast (physics, two lasers at 40 Hz, stereo
   at 10 Hz, three nodes in two processes), measured on /clock from a third process; and the
   same at real_time_factor 1, to check that it keeps up and at what stereo rate.
Also the time per laser scan (1081 beams) and per stereo pair (2 x 640x480 RGB, offscreen EGL).

--repeat N runs each in-process row N times and prints the median and the range; --baseline
puts another scene.py beside this one, run for run in the same process (rows it cannot run
show -), e.g. the last commit's:
    git show HEAD:ros2_ws/src/excavator_sim/excavator_sim/scene.py > /tmp/scene_head.py
    python bench/bench_sim.py --skip-graph --repeat 5 --baseline /tmp/scene_head.py
"""
import argparse
import dataclasses
import importlib.util
import os
from pathlib import Path
import platform
import signal
import statistics
import subprocess
import sys
import time

from excavator_sim import scene as scene_module
from excavator_sim.scene import Scene
from excavator_sim.sensors import PlanarLaser, StereoRig
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / 'tests'))  # tests/graph.py: fresh_domain, ros_env


def rtf_core(n_particles: int, seconds: float, swing: bool, module=scene_module,
             **config) -> float:
    """Real-time factor of module's Scene stepped in this process (the bench's own PD swings)."""
    scene = module.Scene(module.SceneConfig(n_particles=n_particles, **config))
    q0 = scene.joint_state()[0]
    steps = int(seconds / scene.model.opt.timestep)
    t0 = time.perf_counter()
    for k in range(steps):
        if swing:  # a joint PD tracking a 0.5 rad swing sinusoid, the bucket full
            q, qd, _ = scene.joint_state()
            target = q0 + np.array([0.5 * np.sin(0.8 * scene.time), 0.0, 0.0, 0.0])
            tau = scene.data.qfrc_bias[scene.dadr] + np.array([4e5, 6e6, 3e6, 8e5]) * (
                target - q) - np.array([1e5, 1.5e6, 6e5, 1e5]) * qd
            scene.set_command(tau)
        scene.step(1)
    wall = time.perf_counter() - t0
    if n_particles:
        assert scene.payload_status()['in_bucket'] == n_particles, 'the payload spilled'
    return seconds / wall


def sensor_costs(repeats: int = 50):
    scene = Scene()
    laser = PlanarLaser(scene.model, 'laser_upper')
    t0 = time.perf_counter()
    for _ in range(repeats):
        laser.scan(scene.data)
    scan_ms = (time.perf_counter() - t0) / repeats * 1e3
    rig = StereoRig(scene.model)
    rig.render(scene.data)
    t0 = time.perf_counter()
    for _ in range(repeats // 5):
        rig.render(scene.data)
    pair_ms = (time.perf_counter() - t0) / (repeats // 5) * 1e3
    rig.close()
    return scan_ms, pair_ms


def rtf_graph(fast: bool, wall_seconds: float):
    """Start start_sim.sh, listen to /clock and the stereo stamps from this process."""
    from excavator_common.timeutil import stamp_s
    from graph import fresh_domain, Listener, ros_env
    from rclpy.qos import qos_profile_sensor_data
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import CameraInfo
    domain = fresh_domain()
    env = ros_env(domain)
    args = [str(ROOT / 'scripts' / 'start_sim.sh')] + (['--fast'] if fast else [])
    proc = subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT,
                            start_new_session=True)
    listener = Listener('bench_listener', domain)  # its own context on that domain
    node = listener.node
    clocks, pairs = [], []
    node.create_subscription(Clock, '/clock', lambda m: clocks.append(
        (time.monotonic(), stamp_s(m.clock))), 100)
    node.create_subscription(CameraInfo, '/stereo/right/camera_info', lambda m: pairs.append(
        stamp_s(m.header.stamp)), qos_profile_sensor_data)
    try:
        deadline = time.monotonic() + 60
        while not pairs and time.monotonic() < deadline:
            time.sleep(0.1)
        w0, s0 = clocks[-1]
        n0 = len(pairs)
        time.sleep(wall_seconds)
        w1, s1 = clocks[-1]
        stereo_hz = (len(pairs) - n0) / (s1 - s0)
        return (s1 - s0) / (w1 - w0), stereo_hz
    finally:
        listener.close()
        proc.send_signal(signal.SIGTERM)
        proc.wait(30)


CORE_ROWS = [  # name, particles, swinging, SceneConfig fields
    ('physics alone (no payload), brakes', 0, False, {}),
    ('physics alone (no payload), swinging', 0, True, {}),
    ('physics + payload (100), at rest, brakes', 100, False, {}),
    ('physics + payload (100), at rest, brakes, sleep off', 100, False,
     {'sleep_tolerance': 0.0}),
    ('physics + payload (100), swinging', 100, True, {}),
]


def load_scene_module(path: str):
    """Import a scene.py from a file (another version of excavator_sim.scene)."""
    spec = importlib.util.spec_from_file_location('baseline_scene', path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def figure(values) -> str:
    if not values:
        return '-'
    if len(values) == 1:
        return f'{values[0]:.1f}x'
    return f'{statistics.median(values):.1f}x ({min(values):.1f} to {max(values):.1f})'


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--seconds', type=float, default=10.0, help='[s] of sim time per core run')
    ap.add_argument('--skip-graph', action='store_true', help='only the in-process figures')
    ap.add_argument('--repeat', type=int, default=1, help='runs of each in-process row')
    ap.add_argument('--baseline', metavar='SCENE_PY', help='another scene.py to run beside')
    ns = ap.parse_args()
    print(f'machine: {platform.machine()}, {os.cpu_count()} cores, Python '
          f'{platform.python_version()}, MuJoCo {__import__("mujoco").__version__}')
    modules = [scene_module] + ([load_scene_module(ns.baseline)] if ns.baseline else [])
    results = {}
    for _ in range(max(1, ns.repeat)):
        for name, n, swing, config in CORE_ROWS:
            for module in modules:  # interleaved: a load on the machine hits both alike
                fields = {f.name for f in dataclasses.fields(module.SceneConfig)}
                if set(config) <= fields:
                    results.setdefault((name, module), []).append(
                        rtf_core(n, ns.seconds, swing, module, **config))
    scan_ms, pair_ms = sensor_costs()
    header = ' | baseline' if ns.baseline else ''
    print(f'\n| configuration | real-time factor{header} |\n|---|---:|' + '---:|' * bool(header))
    for name, *_ in CORE_ROWS:
        cells = ' | '.join(figure(results.get((name, module))) for module in modules)
        print(f'| {name} | {cells} |')
    if ns.baseline:
        print(f'\n(baseline: {ns.baseline}; {max(1, ns.repeat)} runs of {ns.seconds:g} s each, '
              'median and range)')
    if not ns.skip_graph:
        fast_rtf, fast_stereo = rtf_graph(True, 20.0)
        rt_rtf, rt_stereo = rtf_graph(False, 20.0)
        print(f'| whole simulator, --fast (lasers 40 Hz, stereo as fast as it renders) | '
              f'{fast_rtf:.2f}x (stereo {fast_stereo:.1f} Hz of sim time) |')
        print(f'| whole simulator, real time (lasers 40 Hz, stereo 10 Hz) | {rt_rtf:.2f}x '
              f'(stereo {rt_stereo:.1f} Hz of sim time) |')
    print(f'\n| sensor | time |\n|---|---:|\n| one laser scan, 1081 beams | {scan_ms:.2f} ms |\n'
          f'| one stereo pair, 2 x 640x480 RGB | {pair_ms:.1f} ms |')
    sys.stdout.flush()


if __name__ == '__main__':
    main()
