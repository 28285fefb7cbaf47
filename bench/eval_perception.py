#!/usr/bin/env python3
"""Accuracy, rate and latency of the truck pose estimator against the simulator's ground truth.

    scripts/evaluate_perception.sh [--beside N] [--in-view N] [--seed S] [--check]

Starts scripts/start_sim.sh (real-time factor 1, default sensor noise) and
scripts/start_perception.sh (lasers and stereo fused) on a ROS domain of its own, and listens
from this process over DDS. /sim/truck_pose is read here, for the comparison only.

1. Rate and latency, with the truck at the simulator's default pose (beside the machine): the
   rate of /truck/pose in sim time and in wall time, and the wall latency from the arrival here
   of /scan/upper to the arrival here of the /truck/pose with the same stamp (so it includes one
   DDS hop more than the node's own figure, which its log line gives and this prints too).
2. Accuracy: random truck poses set through /mujoco_sim/set_truck_pose. For each pose the last
   estimate stamped between `settle` and `settle + window` seconds of sim time after the move is
   compared with /sim/truck_pose: /truck/pose (fused), and the node's per-sensor estimates
   ~/lasers/pose and ~/stereo/pose (the same fits that start_perception.sh --no-stereo or
   --no-lasers would publish on /truck/pose; fusion only combines them).
   * distance: from the swing axis (base_link origin) to the truck frame's origin (on the ground
     under the bed's centre), uniform in [4, 8] m;
   * yaw: the truck's yaw in base_link, uniform in [-30, 30] deg (0: parallel to the machine,
     cab forward);
   * both sides: poses alternate between y > 0 (left) and y < 0 (right);
   * bearing of the truck's origin from the machine's x axis (the turret faces x): set "beside"
     |bearing| in [60, 120] deg, the loading position, outside the forward-looking cameras'
     90 deg view; set "in view" |bearing| in [10, 35] deg, inside it (poses where the truck
     would touch the hanging bucket are skipped, as are those the simulator refuses).
   A pose where a sensor gave no estimate counts in "estimated", not in the errors. An estimate
   stamped after the move (the /clock heard here when the service answered, plus 50 ms for
   that clock's lag) but before `settle` that is more than 0.25 m off counts as "wrong
   transient".
"""
import argparse
import math
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from typing import Dict, List, Optional, Tuple

from excavator_common.spin import SpinThread
from excavator_interfaces.msg import LoadGoal
from excavator_interfaces.srv import SetTruckPose
from excavator_perception.machine import _inside, joints_from_state, MachineModel
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState, LaserScan

ROOT = Path(__file__).resolve().parent.parent
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
TOPICS = {'fused': '/truck/pose', 'lasers': '/truck_pose_estimator/lasers/pose',
          'stereo': '/truck_pose_estimator/stereo/pose'}
TRUCK_LENGTH = (-3.0, 4.2)   # [m] the truck's footprint along its x (scene.xml: chassis, cab)
TRUCK_WIDTH = 1.2            # [m] half width
TRUCK_TOP = 2.8              # [m] top of the cab
CLOCK_LAG = 0.05             # [s] of sim time: the /clock heard here is at most this late


def st(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def yaw_of(q) -> float:
    return 2.0 * math.atan2(q.z, q.w)


def wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class Wire:
    """Everything this evaluation listens to, kept with its wall arrival time."""

    def __init__(self):
        rclpy.init()
        self.node = rclpy.create_node('evaluate_perception')
        self.lock = threading.Lock()
        self.clock = 0.0
        self.scan_arrival: Dict[float, float] = {}
        self.poses: Dict[str, List[Tuple[float, PoseWithCovarianceStamped]]] = \
            {k: [] for k in TOPICS}
        self.truth: Optional[PoseStamped] = None
        self.joints: Optional[JointState] = None
        self.goals: List[LoadGoal] = []
        n = self.node
        n.create_subscription(Clock, '/clock', self._on_clock, 10)
        n.create_subscription(LaserScan, '/scan/upper', self._on_scan, qos_profile_sensor_data)
        for key, topic in TOPICS.items():
            n.create_subscription(PoseWithCovarianceStamped, topic,
                                  lambda m, k=key: self._on_pose(k, m), LATCHED)
        n.create_subscription(PoseStamped, '/sim/truck_pose', self._on_truth, LATCHED)
        n.create_subscription(JointState, '/joint_states', self._on_joints, RELIABLE)
        n.create_subscription(LoadGoal, '/truck/load_goal', self._on_goal, LATCHED)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(n)
        self.spinner = SpinThread(self.executor, 'eval_perception_spin')

    def _on_clock(self, m: Clock) -> None:
        self.clock = st(m.clock)

    def _on_scan(self, m: LaserScan) -> None:
        with self.lock:
            self.scan_arrival.setdefault(st(m.header.stamp), time.monotonic())

    def _on_pose(self, key: str, m: PoseWithCovarianceStamped) -> None:
        with self.lock:
            self.poses[key].append((time.monotonic(), m))

    def _on_truth(self, m: PoseStamped) -> None:
        self.truth = m

    def _on_joints(self, m: JointState) -> None:
        self.joints = m

    def _on_goal(self, m: LoadGoal) -> None:
        with self.lock:
            self.goals.append(m)

    def wait(self, what, timeout: float, predicate) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return
            time.sleep(0.05)
        raise RuntimeError(f'timed out after {timeout:.0f} s waiting for {what}')

    def wait_sim(self, seconds: float) -> None:
        start = self.clock
        self.wait(f'{seconds} s of sim time', 20.0 * seconds + 30.0,
                  lambda: self.clock - start >= seconds)

    def set_truck(self, x: float, y: float, yaw: float) -> Tuple[bool, str]:
        client = self.node.create_client(SetTruckPose, '/mujoco_sim/set_truck_pose')
        if not client.wait_for_service(timeout_sec=30.0):
            raise RuntimeError('/mujoco_sim/set_truck_pose is not available')
        req = SetTruckPose.Request()
        req.pose.position.x, req.pose.position.y = x, y
        req.pose.orientation.w, req.pose.orientation.z = math.cos(yaw / 2), math.sin(yaw / 2)
        res = client.call(req, timeout_sec=10.0)
        self.node.destroy_client(client)
        if res is None:
            raise RuntimeError('set_truck_pose did not answer')
        return res.success, res.message

    def close(self) -> None:
        self.spinner.stop()
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown()


def start(script: str, args: List[str], env: dict, log: Path) -> subprocess.Popen:
    return subprocess.Popen([str(ROOT / 'scripts' / script)] + args, env=env,
                            stdout=open(log, 'w'), stderr=subprocess.STDOUT,
                            start_new_session=True)


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(20.0)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def touches_arm(machine: MachineModel, x: float, y: float, yaw: float,
                margin: float = 0.3) -> bool:
    """Would a truck at (x, y, yaw) touch the machine's arm or bucket as they hang now?"""
    u = np.arange(TRUCK_LENGTH[0], TRUCK_LENGTH[1] + 1e-9, 0.2)
    v = np.arange(-TRUCK_WIDTH, TRUCK_WIDTH + 1e-9, 0.2)
    w = np.arange(0.6, TRUCK_TOP + 1e-9, 0.3)
    g = np.stack(np.meshgrid(u, v, w, indexing='ij'), -1).reshape(-1, 3)
    c, s = math.cos(yaw), math.sin(yaw)
    pts = np.column_stack([x + c * g[:, 0] - s * g[:, 1], y + s * g[:, 0] + c * g[:, 1],
                           g[:, 2]])
    arm = [v for v in machine.geoms() if v.body in ('boom', 'stick', 'bucket')]
    mask = np.zeros(len(pts), dtype=bool)
    for v in arm:
        mask |= _inside((pts - v.pos) @ v.rot, v.kind, v.size, margin)
    return bool(mask.any())


def sample_poses(rng, n: int, bearings: Tuple[float, float], machine: MachineModel
                 ) -> List[Tuple[float, float, float, float]]:
    out = []
    while len(out) < n:
        side = 1.0 if len(out) % 2 == 0 else -1.0
        d = rng.uniform(4.0, 8.0)
        b = side * math.radians(rng.uniform(*bearings))
        yaw = math.radians(rng.uniform(-30.0, 30.0))
        x, y = d * math.cos(b), d * math.sin(b)
        if touches_arm(machine, x, y, yaw):
            continue
        out.append((x, y, yaw, d))
    return out


def measure_rate(wire: Wire, seconds: float, tmp: Path) -> dict:
    """/truck/pose rate (sim and wall time) and scan-to-estimate wall latency [ms]."""
    with wire.lock:
        for v in wire.poses.values():
            v.clear()
    log0 = len((tmp / 'perception.log').read_text())
    t0_sim, t0 = wire.clock, time.monotonic()
    time.sleep(seconds)
    t1_sim, t1 = wire.clock, time.monotonic()
    with wire.lock:
        fused = list(wire.poses['fused'])
        stereo = list(wire.poses['stereo'])
        arrival = dict(wire.scan_arrival)
    lat = np.array([w - arrival[st(m.header.stamp)] for w, m in fused
                    if st(m.header.stamp) in arrival]) * 1e3
    stamps = sorted(st(m.header.stamp) for _, m in fused)
    return {'sim_rate': (len(stamps) - 1) / (stamps[-1] - stamps[0]) if len(stamps) > 1
            else 0.0,
            'wall_rate': len(fused) / (t1 - t0), 'rtf': (t1_sim - t0_sim) / (t1 - t0),
            'lat': lat, 'stereo_rate': len(stereo) / max(t1_sim - t0_sim, 1e-9),
            'node': re.findall(r'lasers: .*', (tmp / 'perception.log').read_text()[log0:]),
            'load': os.getloadavg()}


def errors(msg: PoseWithCovarianceStamped, truth: PoseStamped) -> Tuple[float, float, float]:
    """Position error [m], yaw error [rad], squared Mahalanobis distance of x, y."""
    p, t = msg.pose.pose, truth.pose
    d = np.array([p.position.x - t.position.x, p.position.y - t.position.y])
    cov = np.array(msg.pose.covariance).reshape(6, 6)[:2, :2]
    try:
        m2 = float(d @ np.linalg.solve(cov, d))
    except np.linalg.LinAlgError:
        m2 = math.inf
    return float(np.linalg.norm(d)), abs(wrap(yaw_of(p.orientation) - yaw_of(t.orientation))), m2


def table(rows: List[Tuple[str, str, dict]]) -> str:
    out = ['| sensor | set | estimated | median position error | worst position error | '
           'median yaw error | worst yaw error | inside 99 % ellipse | wrong transients |',
           '|---|---|---:|---:|---:|---:|---:|---:|---:|']
    for sensor, name, r in rows:
        e = np.array(r['pos'])
        y = np.degrees(np.array(r['yaw']))
        m2 = np.array(r['m2'])
        est = (f'{len(e)} / {r["n"]} (left {r["left"][0]}/{r["left"][1]}, right '
               f'{r["right"][0]}/{r["right"][1]})')
        if len(e):
            out.append(f'| {sensor} | {name} | {est} | {100 * np.median(e):.1f} '
                       f'cm | {100 * e.max():.1f} cm | {np.median(y):.2f} deg | {y.max():.2f} '
                       f'deg | {100 * np.mean(m2 <= 9.21):.0f} % | {r["wrong"]} |')
        else:
            out.append(f'| {sensor} | {name} | {est} | - | - | - | - | - | '
                       f'{r["wrong"]} |')
    return '\n'.join(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--beside', type=int, default=32, help='poses beside the machine')
    ap.add_argument('--in-view', type=int, default=30, help="poses in the cameras' view")
    ap.add_argument('--seed', type=int, default=1)
    ap.add_argument('--settle', type=float, default=1.5, help='[s] of sim time after a move')
    ap.add_argument('--window', type=float, default=1.0, help='[s] of sim time to take from')
    ap.add_argument('--rate-time', type=float, default=20.0, help='[s] wall, rate/latency')
    ap.add_argument('--check', action='store_true', help='exit 1 if a fused target is missed '
                    'or a pose beside the machine got no estimate')
    ap.add_argument('--domain', type=int, default=80 + os.getpid() % 10,
                    help='ROS_DOMAIN_ID of the run (default: one of 80-89)')
    ns = ap.parse_args()

    os.environ['ROS_DOMAIN_ID'] = str(ns.domain)
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    tmp = Path(tempfile.mkdtemp(prefix='eval_perception_'))
    # The truck moves at once: the settle and the transients are measured from the move.
    sim = start('start_sim.sh', ['-p', 'truck_move_time:=0.0'], env, tmp / 'sim.log')
    time.sleep(3.0)
    perc = start('start_perception.sh', [], env, tmp / 'perception.log')
    wire = Wire()
    try:
        wire.wait('the first /truck/pose (are the simulator and the estimator starting? logs '
                  f'in {tmp})', 120.0, lambda: len(wire.poses['fused']) > 0)
        wire.wait('joint states', 10.0, lambda: wire.joints is not None)
        machine = MachineModel()
        machine.set_joints(joints_from_state(wire.joints.name, wire.joints.position))

        # 1. Rate and latency at the default truck pose (beside: the cameras see no truck).
        rate_rows = [('truck beside (lasers fit; stereo finds no truck)',
                      measure_rate(wire, ns.rate_time, tmp))]

        # 2. Accuracy.
        rng = np.random.default_rng(ns.seed)
        sets = [('beside', sample_poses(rng, ns.beside, (60.0, 120.0), machine)),
                ('in view', sample_poses(rng, ns.in_view, (10.0, 35.0), machine))]
        results = {(k, name): {'pos': [], 'yaw': [], 'm2': [], 'n': 0, 'wrong': 0,
                               'left': [0, 0], 'right': [0, 0]}
                   for k in TOPICS for name, _ in sets}
        per_pose = []
        refused = 0
        for name, poses in sets:
            for x, y, yaw, d in poses:
                ok, why = wire.set_truck(x, y, yaw)
                if not ok:
                    refused += 1
                    continue
                # The /clock heard here lags the simulator by up to one period and the DDS
                # delay: scans taken just before the move can be stamped after this reading.
                t_set = wire.clock + CLOCK_LAG
                wire.wait_sim(ns.settle + ns.window)
                wire.wait('the moved truck on /sim/truck_pose', 10.0,
                          lambda: abs(wire.truth.pose.position.x - x) < 1e-6
                          and abs(wire.truth.pose.position.y - y) < 1e-6)
                truth = wire.truth
                row = [name, f'{d:.2f}', f'{math.degrees(math.atan2(y, x)):.0f}',
                       f'{math.degrees(yaw):.0f}']
                for key in TOPICS:
                    with wire.lock:
                        msgs = [m for _, m in wire.poses[key]
                                if st(m.header.stamp) > t_set]
                    r = results[(key, name)]
                    r['n'] += 1
                    r['left' if y > 0 else 'right'][1] += 1
                    early = [m for m in msgs if st(m.header.stamp) < t_set + ns.settle]
                    wrong = [(st(m.header.stamp) - t_set, errors(m, truth)[0]) for m in early
                             if errors(m, truth)[0] > 0.25]
                    r['wrong'] += len(wrong)
                    for dt, e in wrong:
                        print(f'  wrong transient on {key}: {100 * e:.0f} cm off, stamped '
                              f'{dt:.3f} s after the move', flush=True)
                    late = [m for m in msgs if t_set + ns.settle <= st(m.header.stamp)
                            <= t_set + ns.settle + ns.window]
                    if late:
                        r['left' if y > 0 else 'right'][0] += 1
                        e, ey, m2 = errors(late[-1], truth)
                        r['pos'].append(e)
                        r['yaw'].append(ey)
                        r['m2'].append(m2)
                        row.append(f'{100 * e:.1f} cm {math.degrees(ey):.2f} deg')
                    else:
                        row.append('-')
                per_pose.append(row)
                print(' | '.join(row), flush=True)

        ok, why = wire.set_truck(7.0, 3.0, 0.3)
        if ok:
            wire.wait_sim(2.0)
            rate_rows.append(("truck in the cameras' view at (7.0, 3.0) m, 17 deg (stereo "
                              'fits too)', measure_rate(wire, ns.rate_time, tmp)))

        print('\n## Truck pose accuracy (simulator, default sensor noise)\n')
        print(f'Distance: swing axis to the truck frame origin, uniform 4-8 m. Yaw: uniform '
              f'+-30 deg in base_link. Both sides: alternating y > 0 (left) and y < 0 (right). '
              f'"beside": |bearing| 60-120 deg (out of the cameras\' view); "in view": '
              f'|bearing| 10-35 deg. Seed {ns.seed}; each estimate is the last stamped '
              f'{ns.settle:.1f}-{ns.settle + ns.window:.1f} s of sim time after the move. '
              f'{refused} sampled poses refused by the simulator. Per-sensor rows: the '
              "estimator's ~/lasers/pose and ~/stereo/pose.\n")
        rows = []
        for key in TOPICS:
            for name, _ in sets:
                rows.append((key, name, results[(key, name)]))
            a, b = results[(key, sets[0][0])], results[(key, sets[1][0])]
            both = {f: a[f] + b[f] for f in ('pos', 'yaw', 'm2', 'n', 'wrong')}
            both.update({f: [a[f][0] + b[f][0], a[f][1] + b[f][1]] for f in ('left', 'right')})
            rows.append((key, 'all', both))
        print(table(rows))
        print('\n## Rate and latency (fused output /truck/pose)\n')
        for title, m in rate_rows:
            lat = m['lat']
            print(f'{title}; sim at {m["rtf"]:.2f}x real time, load average '
                  f'{m["load"][0]:.1f}\n')
            print('| figure | value |\n|---|---:|')
            print(f'| /truck/pose rate, sim time | {m["sim_rate"]:.1f} Hz |')
            print(f'| /truck/pose rate, wall time | {m["wall_rate"]:.1f} Hz |')
            print(f'| ~/stereo/pose rate, sim time | {m["stereo_rate"]:.1f} Hz |')
            if lat.size:
                print(f'| latency, /scan/upper arrival -> /truck/pose arrival (same stamp), '
                      f'over DDS | p50 {np.median(lat):.0f} ms, p95 {np.percentile(lat, 95):.0f} '
                      f'ms, max {lat.max():.0f} ms (n = {lat.size}) |')
            for line in m['node'][-2:]:
                print(f"| node's own log (arrival -> publication) | {line.strip()} |")
            print()
        sim_rate = min(m['sim_rate'] for _, m in rate_rows)
        lat = np.concatenate([m['lat'] for _, m in rate_rows])
        fused_all = [r for r in rows if r[0] == 'fused' and r[1] == 'all'][0][2]
        beside = results[('fused', 'beside')]
        e = np.array(fused_all['pos'])
        y = np.degrees(np.array(fused_all['yaw']))
        met = (len(e) >= 30 and np.median(e) <= 0.05 and e.max() <= 0.10
               and np.median(y) <= 1.0 and y.max() <= 3.0)
        rate_ok = bool(sim_rate >= 10.0 and lat.size and np.percentile(lat, 95) <= 100.0)
        missing = fused_all['n'] - len(e)
        print(f'\nTargets (fused; median <= 5 cm, worst <= 10 cm, median <= 1 deg, worst <= 3 '
              f'deg over >= 30 estimated poses): {"met" if met else "NOT met"} over the '
              f'{len(e)} estimated poses; {missing} of {fused_all["n"]} poses got no estimate '
              f'({beside["n"] - len(beside["pos"])} of them beside the machine). Rate >= 10 Hz '
              f'(sim time) and p95 latency <= 100 ms: {"met" if rate_ok else "NOT met"}.')
        print(f'(logs in {tmp})')
        complete = len(beside['pos']) == beside['n']
        return 0 if (met and rate_ok and complete) or not ns.check else 1
    finally:
        wire.close()
        stop(perc)
        stop(sim)


if __name__ == '__main__':
    sys.exit(main())
