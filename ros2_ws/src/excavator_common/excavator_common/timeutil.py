"""Stamps and times: builtin_interfaces/Time to and from seconds, through rclpy's Time.

Nodes run on sim time (`use_sim_time` from their YAML), so these are seconds of sim time there.
"""
from builtin_interfaces.msg import Time as TimeMsg
from rclpy.clock import Clock
from rclpy.time import Time


def stamp_s(stamp: TimeMsg) -> float:
    """A message stamp in seconds."""
    return Time.from_msg(stamp).nanoseconds * 1e-9


def to_stamp(seconds: float) -> TimeMsg:
    """Seconds as a message stamp (rounded to the nanosecond)."""
    return Time(nanoseconds=int(round(seconds * 1e9))).to_msg()


def now_s(clock: Clock) -> float:
    """A clock's time now in seconds (sim time on a node with use_sim_time)."""
    return clock.now().nanoseconds * 1e-9
