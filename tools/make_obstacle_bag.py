#!/usr/bin/env python3
"""Make the shipped obstacle bag bags/obstacle_scans: the real simulator's lasers among poles and
a walking person, with the simulator's truth for a test's comparison.

    source scripts/env.sh && python tools/make_obstacle_bag.py [--out DIR] [--seconds S] [--force]

Starts scripts/start_sim.sh --no-stereo (real-time factor 1, the truck at its default pose,
x 1, y 6 m, yaw 0; the machine at rest at its start joints) on a ROS domain of its own, then
scripts/record_demo.sh OUT /clock /joint_states /scan/upper /scan/lower /sim/obstacles
/sim/truck_pose --zstd. Once the recorder has every topic, it places the obstacles with
/mujoco_sim/set_obstacles (so the bag holds the scans before they appear too: the detection
latency can be read from it), lets `--seconds` of sim time pass, stops the recorder with
SIGINT (it closes the bag) and the simulator with SIGTERM. The obstacles (base_link):

  pole A   x 4.5, y -2.0 m, radius 0.30 m, height 3.0 m
  pole B   x 8.0, y  2.5 m, radius 0.15 m, height 4.0 m
  pole C   x 6.0, y -6.5 m, radius 0.45 m, height 3.0 m
  person   from x 9.5, y -4.5 m, radius 0.25 m, height 2.0 m, walking at (-1.4, 0) m/s: it
           crosses the lower laser's plane (1.9 m) only, not the upper one (2.4 m)

/sim/obstacles and /sim/truck_pose are ground truth: a test compares with them, and nothing
that estimates may read them.
"""
import argparse
import math
from pathlib import Path
import shutil
import signal
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / 'tests'))  # tests/graph.py: fresh_domain, ros_env, Script
from graph import fresh_domain, Listener, ros_env, Script  # noqa: E402, I100
from excavator_interfaces.srv import SetObstacles  # noqa: E402, I100
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

TOPICS = ['/clock', '/joint_states', '/scan/upper', '/scan/lower', '/sim/obstacles',
          '/sim/truck_pose']
# x, y [m], radius [m], height [m], vx, vy [m/s]
OBSTACLES = [(4.5, -2.0, 0.30, 3.0, 0.0, 0.0), (8.0, 2.5, 0.15, 4.0, 0.0, 0.0),
             (6.0, -6.5, 0.45, 3.0, 0.0, 0.0), (9.5, -4.5, 0.25, 2.0, -1.4, 0.0)]


def wait_log(script: Script, words: str, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if words in script.output():
            return
        if script.proc.poll() is not None:
            break
        time.sleep(0.1)
    raise RuntimeError(f'no {words!r} from {script.log_path.name} after {timeout:.0f} s; its '
                       f'log ends:\n{script.output()[-2000:]}')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--out', type=Path, default=ROOT / 'bags' / 'obstacle_scans')
    parser.add_argument('--seconds', type=float, default=3.5,
                        help='sim time recorded after the obstacles are placed [s]')
    parser.add_argument('--force', action='store_true', help='replace --out if it exists')
    args = parser.parse_args()
    if args.out.exists() and not args.force:
        print(f'{args.out} exists; pass --force to replace it', file=sys.stderr)
        return 2
    work = Path(tempfile.mkdtemp(prefix='make_obstacle_bag.'))
    domain = fresh_domain()
    env = ros_env(domain)
    scripts = []
    listener = None
    try:
        sim = Script(['start_sim.sh', '--no-stereo'], env, work / 'sim.log')
        scripts.append(sim)
        listener = Listener('make_obstacle_bag', domain)
        listener.record(Clock, '/clock', QoSProfile(depth=10,
                                                    reliability=ReliabilityPolicy.BEST_EFFORT),
                        keep=5)
        listener.wait_for(lambda: listener.sim_now() > 0.0, 180.0, "the simulator's /clock")
        bag = work / 'obstacle_scans'
        recorder = Script(['record_demo.sh', str(bag)] + TOPICS + ['--zstd'], env,
                          work / 'recorder.log')
        scripts.append(recorder)
        for topic in TOPICS:
            if topic != '/sim/obstacles':  # published once the service has placed some
                wait_log(recorder, f'recording {topic} ', 60.0)
        t_rec = listener.sim_now()
        listener.wait_sim(t_rec + 0.3, 'scans without obstacles')
        req = SetObstacles.Request()
        req.x, req.y, req.radius, req.height, req.vx, req.vy = (
            [float(o[i]) for o in OBSTACLES] for i in range(6))
        res = listener.call(SetObstacles, '/mujoco_sim/set_obstacles', req)
        if not res.success:
            raise RuntimeError(f'set_obstacles refused: {res.message}')
        t_set = listener.sim_now()
        print(f'[make_obstacle_bag] sim time {t_set:.2f} s: {res.message}')
        listener.wait_sim(t_set + args.seconds, 'the recording')
        rc = recorder.stop(signal.SIGINT, timeout=30.0)
        if rc not in (0, 130, -signal.SIGINT):
            raise RuntimeError(f'the recorder ended with {rc}:\n{recorder.output()[-2000:]}')
        print('\n'.join('  ' + line for line in recorder.output().splitlines()
                        if not line.startswith('[')))
        if args.out.exists():
            shutil.rmtree(args.out)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(bag), str(args.out))
        size = sum(f.stat().st_size for f in args.out.iterdir())
        print(f'[make_obstacle_bag] {args.out} ({size / 1024:.0f} KB), recorded from '
              f'{t_rec:.2f} s, obstacles placed at {t_set:.2f} s, for '
              f'{args.seconds:g} s more; speed of the person '
              f'{math.hypot(OBSTACLES[-1][4], OBSTACLES[-1][5]):.1f} m/s')
        return 0
    finally:
        for script in reversed(scripts):
            script.stop()
        if listener is not None:
            listener.close()
        shutil.rmtree(work, ignore_errors=True)


if __name__ == '__main__':
    sys.exit(main())
