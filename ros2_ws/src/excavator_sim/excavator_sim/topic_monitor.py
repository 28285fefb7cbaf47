"""Listen to the simulator's topics and print what each carries: type, frame, rate in sim time.

Without the ros2 CLI this is the project's `ros2 topic hz` + `ros2 topic echo --once`:

    topic_monitor [--duration S] [--json FILE]

It waits for /clock, then listens for `--duration` seconds of SIM time, so the rates it prints do
not depend on how fast the machine is.
"""
import argparse
import json
import threading
import time
from typing import Dict

from excavator_common.qos import LATCHED, reliable, SENSOR
from excavator_common.spin import SpinThread
from excavator_common.timeutil import stamp_s
from excavator_interfaces.msg import PayloadStatus
from geometry_msgs.msg import PoseStamped
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState, LaserScan

TOPICS = {
    '/clock': (Clock, 'reliable'),
    '/joint_states': (JointState, 'reliable'),
    '/scan/upper': (LaserScan, 'sensor'),
    '/scan/lower': (LaserScan, 'sensor'),
    '/stereo/left/image_raw': (Image, 'sensor'),
    '/stereo/right/image_raw': (Image, 'sensor'),
    '/stereo/left/camera_info': (CameraInfo, 'sensor'),
    '/stereo/right/camera_info': (CameraInfo, 'sensor'),
    '/sim/truck_pose': (PoseStamped, 'latched'),
    '/sim/payload': (PayloadStatus, 'reliable'),
}


def _qos(kind: str) -> QoSProfile:
    return {'sensor': SENSOR, 'latched': LATCHED}.get(kind) or reliable(50)


def _stamp(msg) -> float:
    return stamp_s(msg.clock if isinstance(msg, Clock) else msg.header.stamp)


class Monitor(Node):
    """Counts messages and keeps the first and last sim stamps of each topic."""

    def __init__(self):
        super().__init__('topic_monitor')
        self.stats: Dict[str, dict] = {}
        self.lock = threading.Lock()
        self.sim_now = None
        for name, (msg_type, kind) in TOPICS.items():
            self.create_subscription(msg_type, name, self._cb(name), _qos(kind))

    def _cb(self, name: str):
        def callback(msg) -> None:
            t = _stamp(msg)
            with self.lock:
                if name == '/clock':
                    self.sim_now = t
                s = self.stats.setdefault(name, {'type': type(msg).__name__, 'count': 0,
                                                 'first': t, 'last': t, 'frame': ''})
                s['count'] += 1
                s['last'] = t
                if hasattr(msg, 'header'):
                    s['frame'] = msg.header.frame_id
                if isinstance(msg, JointState):
                    s['sample'] = f'{list(msg.name)} pos {[round(v, 3) for v in msg.position]}'
                elif isinstance(msg, LaserScan):
                    finite = [r for r in msg.ranges if r == r and abs(r) != float('inf')]
                    s['sample'] = (f'{len(msg.ranges)} beams, {len(finite)} echoes, '
                                   f'nearest {min(finite) if finite else float("nan"):.2f} m')
                elif isinstance(msg, Image):
                    s['sample'] = f'{msg.width}x{msg.height} {msg.encoding}'
                elif isinstance(msg, CameraInfo):
                    s['sample'] = f'fx {msg.k[0]:.1f} px, P[3] {msg.p[3]:.2f}'
                elif isinstance(msg, PoseStamped):
                    p = msg.pose.position
                    s['sample'] = f'x {p.x:.3f} y {p.y:.3f} m'
                elif isinstance(msg, PayloadStatus):
                    s['sample'] = (f'bucket {msg.in_bucket} truck {msg.in_truck} '
                                   f'spilled {msg.spilled} of {msg.total}')
        return callback


def main(args=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--duration', type=float, default=5.0, help='[s] of sim time to listen')
    parser.add_argument('--timeout', type=float, default=60.0,
                        help='[s] of wall time to wait for /clock before giving up')
    parser.add_argument('--json', help='also write the statistics to this file')
    ns, ros_args = parser.parse_known_args(args)
    rclpy.init(args=ros_args)
    node = Monitor()
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = SpinThread(executor, 'monitor_spin')
    rc = 0
    try:
        deadline = time.monotonic() + ns.timeout
        while node.sim_now is None and time.monotonic() < deadline:
            time.sleep(0.05)
        if node.sim_now is None:
            print(f'no /clock within {ns.timeout:.0f} s: is the simulator running on '
                  'this ROS_DOMAIN_ID?')
            return 1
        with node.lock:
            node.stats.clear()
            start = node.sim_now
        while node.sim_now - start < ns.duration:
            time.sleep(0.05)
        with node.lock:
            stats = {k: dict(v) for k, v in node.stats.items()}
        print(f'{"topic":28s} {"type":16s} {"frame":22s} {"count":>6s} {"rate":>8s}  sample')
        for name in TOPICS:
            s = stats.get(name)
            if not s:
                print(f'{name:28s} (nothing received)')
                continue
            span = s['last'] - s['first']
            s['rate_hz'] = (s['count'] - 1) / span if span > 0 and s['count'] > 1 else 0.0
            print(f'{name:28s} {s["type"]:16s} {s["frame"]:22s} {s["count"]:6d} '
                  f'{s["rate_hz"]:6.1f}Hz  {s.get("sample", "")}')
        if ns.json:
            with open(ns.json, 'w') as f:
                json.dump({'duration_sim_s': ns.duration, 'topics': stats}, f, indent=1)
    except (KeyboardInterrupt, ExternalShutdownException):
        rc = 130
    finally:
        spinner.stop()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return rc


if __name__ == '__main__':
    raise SystemExit(main())
