"""QoS profiles by role (STYLE.md 5), defined once for every node.

- `SENSOR`: scans, images, point clouds: best effort, the newest few (rclpy's sensor data).
- `RELIABLE`: commands, plans, teleop: reliable, volatile, a queue of 10.
- `LATCHED`: state that late joiners need (truck pose, load goal, status, robot description):
  reliable, transient local, depth 1.
- `NEWEST`: a control loop's measurements: best effort, depth 1, so that a loop that falls
  behind works on the newest sample, never through a queue of old ones.
"""
from rclpy.qos import DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data, QoSProfile
from rclpy.qos import ReliabilityPolicy

SENSOR = qos_profile_sensor_data


def reliable(depth: int = 10) -> QoSProfile:
    """Reliable and volatile, keeping the last `depth` messages."""
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      history=HistoryPolicy.KEEP_LAST)


def latched(depth: int = 1) -> QoSProfile:
    """Reliable and transient local: a late subscriber gets the last `depth` messages."""
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      history=HistoryPolicy.KEEP_LAST,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


RELIABLE = reliable(10)
LATCHED = latched(1)
NEWEST = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
                    history=HistoryPolicy.KEEP_LAST)
