"""The bridge's pure core (no rclpy): which topics, their schemas, who watches, what is latched.

- TopicFilter: the topics to serve, as regular expressions that must match the whole name;
  /rosout, /parameter_events and hidden names (a part starting with '_') are never served.
- ros2msg_schema: a type's schema as ros2 bag writes it into MCAP (the type's .msg, then each
  nested type after a line of '=' and 'MSG: pkg/msg/Name'), from excavator_bags.bagio's Types:
  the one place the project builds that text, so a live view and a bag carry the same schemas.
- Watchers: which WebSocket clients subscribe to which topic. The server calls it from its own
  threads and the node reads it from the executor, so it has a lock.
- LatchedCache: the last messages of a transient-local topic, for a client that subscribes
  after they were sent (the ROS subscription is already matched and will not get them again).
"""
from collections import deque
import re
import threading
from typing import Deque, Dict, Iterable, List, Optional, Set, Tuple

from excavator_bags.bagio import BagError, Types

SCHEMA_ENCODING = 'ros2msg'
MESSAGE_ENCODING = 'cdr'
NEVER_SERVED = ('/rosout', '/parameter_events')
HEAVY_TYPES = ('sensor_msgs/msg/Image', 'sensor_msgs/msg/CompressedImage',
               'sensor_msgs/msg/PointCloud2')


class TopicFilter:
    """Topics to serve: `patterns` are regular expressions, each matched against a whole name."""

    def __init__(self, patterns: Iterable[str]):
        self.patterns = [p for p in patterns if p]
        if not self.patterns:
            raise ValueError('topics: give at least one pattern (".*" serves every topic)')
        try:
            self._compiled = [re.compile(p) for p in self.patterns]
        except re.error as exc:
            raise ValueError(f'topics: {exc.pattern!r} is not a regular expression: {exc}')

    def wants(self, topic: str) -> bool:
        if topic in NEVER_SERVED or any(part.startswith('_') for part in topic.split('/')):
            return False
        return any(c.fullmatch(topic) for c in self._compiled)


def check_patterns(patterns) -> Optional[str]:
    """A parameter check: None if `patterns` make a TopicFilter, else the reason."""
    try:
        TopicFilter(patterns)
    except ValueError as exc:
        return str(exc)
    return None


def ros2msg_schema(types: Types, msgtype: str) -> Tuple[str, str]:
    """(schema name 'pkg/msg/Name', concatenated ros2msg text) of a type; BagError if unknown."""
    name = types.ensure(msgtype, f'{msgtype}: ')
    text, _ = types.msgdef(name)
    return name, text


def is_heavy(msgtype: str) -> bool:
    return msgtype in HEAVY_TYPES


class Watchers:
    """Client ids per topic, set from the server's threads, read from the node's."""

    def __init__(self):
        self._lock = threading.Lock()
        self._by_topic: Dict[str, Set[int]] = {}

    def add(self, topic: str, client: int) -> bool:
        """Returns True if the topic had no watcher before."""
        with self._lock:
            box = self._by_topic.setdefault(topic, set())
            first = not box
            box.add(client)
            return first

    def remove(self, topic: str, client: int) -> bool:
        """Returns True if the topic has no watcher left."""
        with self._lock:
            box = self._by_topic.get(topic, set())
            box.discard(client)
            return not box

    def watched(self) -> Set[str]:
        with self._lock:
            return {t for t, box in self._by_topic.items() if box}

    def count(self, topic: str) -> int:
        with self._lock:
            return len(self._by_topic.get(topic, ()))


class LatchedCache:
    """The last `depth` messages (log time [ns], CDR bytes) of each transient-local topic."""

    def __init__(self):
        self._lock = threading.Lock()
        self._kept: Dict[str, Deque[Tuple[int, bytes]]] = {}

    def latch(self, topic: str, depth: int) -> None:
        with self._lock:
            self._kept[topic] = deque(self._kept.get(topic, ()), maxlen=max(1, depth))

    def forget(self, topic: str) -> None:
        with self._lock:
            self._kept.pop(topic, None)

    def keep(self, topic: str, log_time: int, data: bytes) -> None:
        with self._lock:
            box = self._kept.get(topic)
            if box is not None:
                box.append((log_time, data))

    def kept(self, topic: str) -> List[Tuple[int, bytes]]:
        with self._lock:
            return list(self._kept.get(topic, ()))


__all__ = ['BagError', 'LatchedCache', 'MESSAGE_ENCODING', 'NEVER_SERVED', 'SCHEMA_ENCODING',
           'TopicFilter', 'Types', 'Watchers', 'check_patterns', 'is_heavy', 'ros2msg_schema']
