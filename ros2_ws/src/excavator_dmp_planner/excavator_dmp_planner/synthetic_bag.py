"""Write a synthetic operator-demonstration bag (no rclpy): for tests and examples.

The motion is demo.loading_motion (a left-side truck load), mapped to joints by the IK of the
one machine model and written as sensor_msgs/JointState at 100 Hz with a little joint noise,
idle time before and after, into a real rosbag2 directory (MCAP or sqlite3) with rosbags.

    python -m excavator_dmp_planner.synthetic_bag OUT_DIR [--side left|right]
                                                  [--storage mcap|sqlite3]
"""
import argparse
from pathlib import Path
from typing import Optional, Sequence

from excavator_description.kinematics import ExcavatorKinematics, JOINT_NAMES
import numpy as np

from .demo import LOADING_GOAL, loading_motion, LOADING_START


def demo_joints(duration: float = 5.0, idle_before: float = 0.5, idle_after: float = 0.8,
                rate_hz: float = 100.0, noise_rad: float = 2e-4, seed: int = 0,
                start: Sequence[float] = LOADING_START, goal: Sequence[float] = LOADING_GOAL,
                kinematics: Optional[ExcavatorKinematics] = None):
    """Return (t [s], joints (N, 4) [rad], task (N, 4)) of the synthetic demonstration."""
    kin = kinematics or ExcavatorKinematics()
    t = np.arange(0.0, idle_before + duration + idle_after, 1.0 / rate_hz)
    task = loading_motion(t - idle_before, duration, start, goal)
    ik = kin.ik_trajectory(task, None, kin.nominal)
    if not ik.success:
        raise ValueError(f'the synthetic demonstration is not reachable: {ik.reason}')
    rng = np.random.default_rng(seed)
    joints = ik.q + rng.normal(0.0, noise_rad, ik.q.shape)
    return t, joints, task


def write_bag(out_dir: str, t: np.ndarray, joints: np.ndarray, topic: str = '/joint_states',
              storage: str = 'mcap', t0: float = 12.0) -> Path:
    """Write JointState messages stamped t0 + t [s] (sim time) to a new bag directory."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores
    store = get_typestore(Stores.ROS2_JAZZY)
    JointState = store.types['sensor_msgs/msg/JointState']
    Header = store.types['std_msgs/msg/Header']
    Time = store.types['builtin_interfaces/msg/Time']
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    path = Path(out_dir)
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        conn = writer.add_connection(topic, JointState.__msgtype__, typestore=store)
        for ti, q in zip(t, joints):
            ns = int(round((t0 + ti) * 1e9))
            msg = JointState(header=Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9),
                                           frame_id=''),
                             name=list(JOINT_NAMES), position=np.asarray(q, dtype=np.float64),
                             velocity=np.zeros(4), effort=np.zeros(4))
            writer.write(conn, ns, store.serialize_cdr(msg, JointState.__msgtype__))
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('out', help='bag directory to create (must not exist)')
    ap.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap')
    ap.add_argument('--side', choices=('left', 'right'), default='left',
                    help='the truck on the left (y > 0) or mirrored to the right')
    ns = ap.parse_args(argv)
    mirror = np.array([1.0, -1.0, 1.0, 1.0]) if ns.side == 'right' else np.ones(4)
    t, joints, _ = demo_joints(start=np.asarray(LOADING_START) * mirror,
                               goal=np.asarray(LOADING_GOAL) * mirror)
    print(write_bag(ns.out, t, joints, storage=ns.storage))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
