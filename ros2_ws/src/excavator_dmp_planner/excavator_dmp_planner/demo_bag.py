"""Operator demonstrations from rosbag2 bags, as task-space trajectories (no rclpy).

A demonstration bag holds sensor_msgs/JointState messages, read through excavator_bags.bagio
(the one bag reader of the stack); forward kinematics on the one
machine model turns them into x, y, z [m] of the bucket pivot and q [rad], the bucket pitch.
Every problem raises DemoBagError with a sentence that names the bag and what is wrong.
"""
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

from excavator_bags.bagio import Bag, BagError, normalize_type, open_bag
from excavator_description.kinematics import ExcavatorKinematics, JOINT_NAMES
import numpy as np

JOINT_STATE_TYPE = 'sensor_msgs/msg/JointState'


class DemoBagError(ValueError):
    """A bag that cannot give a demonstration; the message says why."""


@dataclass
class DemoTrajectory:
    """Joint and task-space samples of one demonstration, in the bag's time order."""

    t: np.ndarray          # (N,) [s] header stamps (sim time)
    joints: np.ndarray     # (N, 4) [rad] in JOINT_NAMES order
    task: np.ndarray       # (N, 4) x, y, z [m], q [rad]
    bag: str
    topic: str


def _open(path: Path) -> Bag:
    if not path.exists():
        raise DemoBagError(f'bag {path} does not exist; give a rosbag2 directory '
                           '(with metadata.yaml and .mcap or .db3 files).')
    if not path.is_dir():
        raise DemoBagError(f'bag {path} is a file; give its directory (rosbag2 bags are '
                           'directories with a metadata.yaml).')
    try:
        # No recovery: a demonstration whose recording was killed is repaired first, on purpose.
        return open_bag(path, recover=False)
    except BagError as exc:
        raise DemoBagError(f'bag {path} cannot be opened: {exc}') from None


def read_demo(bag_path: str, topic: str = '/joint_states',
              kinematics: Optional[ExcavatorKinematics] = None,
              joint_names: Sequence[str] = JOINT_NAMES) -> DemoTrajectory:
    """Read the joint states of a demonstration bag and compute the task-space path."""
    path = Path(bag_path).expanduser()
    topic = topic or '/joint_states'
    stamps, rows = [], []
    with _open(path) as bag:
        info = bag.topics.get(topic)
        if info is None:
            have = ', '.join(sorted(bag.topics)) or 'none'
            raise DemoBagError(f'bag {path} has no topic {topic}; its topics: {have}.')
        if normalize_type(info.msgtype) != JOINT_STATE_TYPE:
            raise DemoBagError(f'topic {topic} in bag {path} is {info.msgtype}, not '
                               f'{JOINT_STATE_TYPE}.')
        index = None
        try:
            for raw in bag.messages([topic]):
                msg = bag.deserialize(raw)
                if index is None or len(msg.name) != len(index[1]):
                    names = list(msg.name)
                    missing = [j for j in joint_names if j not in names]
                    if missing:
                        raise DemoBagError(f'joint states on {topic} in bag {path} lack '
                                           f'{", ".join(missing)}.')
                    index = ([names.index(j) for j in joint_names], names)
                pos = np.asarray(msg.position, dtype=float)
                stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
                stamps.append(stamp if stamp > 0.0 else raw.timestamp * 1e-9)
                rows.append(pos[index[0]])
        except BagError as exc:  # a truncated or corrupt chunk
            raise DemoBagError(f'bag {path} is corrupt after {len(rows)} messages on '
                               f'{topic}: {exc}') from None
    if len(rows) < 10:
        raise DemoBagError(f'bag {path} has only {len(rows)} messages on {topic}; a '
                           'demonstration needs at least 10 (a few seconds at 100 Hz).')
    joints = np.vstack(rows)
    kin = kinematics or ExcavatorKinematics()
    finite = np.all(np.isfinite(joints), axis=1)
    task = np.full_like(joints, np.nan)
    task[finite] = kin.fk_batch(joints[finite])
    return DemoTrajectory(np.asarray(stamps), joints, task, str(path), topic)
