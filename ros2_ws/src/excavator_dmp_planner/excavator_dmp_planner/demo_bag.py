"""Operator demonstrations from rosbag2 bags, as task-space trajectories (no rclpy).

A demonstration bag holds sensor_msgs/JointState messages; forward kinematics on the one
machine model turns them into x, y, z [m] of the bucket pivot and q [rad], the bucket pitch.
Every problem raises DemoBagError with a sentence that names the bag and what is wrong.
"""
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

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


def _open_reader(path: Path):
    from rosbags.highlevel import AnyReader
    if not path.exists():
        raise DemoBagError(f'bag {path} does not exist; give a rosbag2 directory '
                           '(with metadata.yaml and .mcap or .db3 files).')
    if not path.is_dir():
        raise DemoBagError(f'bag {path} is a file; give its directory (rosbag2 bags are '
                           'directories with a metadata.yaml).')
    if not (path / 'metadata.yaml').is_file():
        raise DemoBagError(f'bag {path} has no metadata.yaml: it is not a rosbag2 bag, or '
                           'its recording did not finish (re-index it first).')
    try:
        reader = AnyReader([path])
        reader.open()
    except Exception as exc:  # noqa: BLE001 - rosbags raises several types; all mean corrupt
        raise DemoBagError(f'bag {path} cannot be opened: {exc}') from exc
    return reader


def read_demo(bag_path: str, topic: str = '/joint_states',
              kinematics: Optional[ExcavatorKinematics] = None,
              joint_names: Sequence[str] = JOINT_NAMES) -> DemoTrajectory:
    """Read the joint states of a demonstration bag and compute the task-space path."""
    path = Path(bag_path).expanduser()
    topic = topic or '/joint_states'
    reader = _open_reader(path)
    try:
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:
            have = ', '.join(sorted({c.topic for c in reader.connections})) or 'none'
            raise DemoBagError(f'bag {path} has no topic {topic}; its topics: {have}.')
        wrong = [c.msgtype for c in conns if c.msgtype != JOINT_STATE_TYPE]
        if wrong:
            raise DemoBagError(f'topic {topic} in bag {path} is {wrong[0]}, not '
                               f'{JOINT_STATE_TYPE}.')
        stamps, rows = [], []
        index = None
        try:
            for conn, bag_time, raw in reader.messages(connections=conns):
                msg = reader.deserialize(raw, conn.msgtype)
                if index is None or len(msg.name) != len(index[1]):
                    names = list(msg.name)
                    missing = [j for j in joint_names if j not in names]
                    if missing:
                        raise DemoBagError(f'joint states on {topic} in bag {path} lack '
                                           f'{", ".join(missing)}.')
                    index = ([names.index(j) for j in joint_names], names)
                pos = np.asarray(msg.position, dtype=float)
                stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
                stamps.append(stamp if stamp > 0.0 else bag_time * 1e-9)
                rows.append(pos[index[0]])
        except DemoBagError:
            raise
        except Exception as exc:  # noqa: BLE001 - a truncated or corrupt chunk
            raise DemoBagError(f'bag {path} is corrupt after {len(rows)} messages on '
                               f'{topic}: {exc}') from exc
    finally:
        reader.close()
    if len(rows) < 10:
        raise DemoBagError(f'bag {path} has only {len(rows)} messages on {topic}; a '
                           'demonstration needs at least 10 (a few seconds at 100 Hz).')
    joints = np.vstack(rows)
    kin = kinematics or ExcavatorKinematics()
    finite = np.all(np.isfinite(joints), axis=1)
    task = np.full_like(joints, np.nan)
    task[finite] = kin.fk_batch(joints[finite])
    return DemoTrajectory(np.asarray(stamps), joints, task, str(path), topic)
