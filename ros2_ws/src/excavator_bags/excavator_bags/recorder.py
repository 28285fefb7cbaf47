"""record_demo: record topics into a rosbag2 bag (MCAP), byte for byte, like `ros2 bag record`.

    record_demo OUT [TOPIC ...] [--all] [--exclude-regex RE] [--zstd] [--wall-time]
                [--flush-period S]

OUT is a new directory. Without TOPICs it records DEFAULT_TOPICS; with them, those (and always
/demo/marker). --all records every topic in the graph except /rosout, /parameter_events and
hidden ones, and those that --exclude-regex matches (as `ros2 bag record --exclude-regex`: a
Python regular expression searched in the topic's name; topics named on the command line are
recorded anyway). The graph's main job records `--all --exclude-regex '/compressed$'`: a
subscriber to stereo/*/image_raw/compressed makes the simulator code every image, and the raw
images are in the bag already. Topics that are not there yet are picked up when a publisher
appears: the graph is scanned again every --rescan-period seconds. Ctrl-C or SIGTERM publish
the 'stop' marker, close the bag (index, summary, metadata.yaml) and print a per-topic table of
received and written counts.

Design (each point measured or checked in tests/test_bag_graph.py):
- Bytes: subscriptions are raw (rclpy raw=True); the serialized CDR goes into the bag unchanged,
  as DDS delivered it (from another process, Fast DDS pads it with zeros to a multiple of 4
  bytes; the recorder's own markers, taken inside its process, are unpadded).
- Timestamps: receive time in SIM time, as rosbag2 with use_sim_time does, so that a bag replays
  with the timing the machine saw. The recorder keeps sim time itself: it is the latest /clock
  message it has taken (one subscription, taken in the same executor as the data, so a message
  is never stamped with a clock it has not yet seen). Messages taken before the first /clock
  (latched ones, the 'start' marker) are held and written with that first /clock's time.
  A sim reset makes sim time jump back; the bag's times then jump back too (warned).
  --wall-time stamps with the system clock instead (for a graph without /clock).
- QoS: each topic is subscribed to once it has a publisher, with the publishers' reliability
  (best effort if any publisher is) and durability (transient local only if all are), and a deep
  queue (2000; 100 for images and point clouds) so that a busy moment loses nothing here. What
  a reliable publisher's own history (its depth) cannot repair after a longer stall of this
  process, DDS reports as lost: the table's `lost` column and a line under it say how many and
  why (the simulator keeps 1000 for /clock, /joint_states and /sim/payload, 10 s at 100 Hz;
  tests/test_bag_graph.py stalls the recorder 4 s of sim time and loses nothing). The
  publishers' profiles are written to offered_qos_profiles, which play_bag reads.
- Markers: std_msgs/String on /demo/marker, reliable and volatile. The recorder publishes
  'start' once its own subscription matches and 'stop' on Ctrl-C/SIGTERM, and records both
  (and anybody else's) through its subscription, so the markers are on the bag's time axis.
- Kill safety: every --flush-period seconds (wall) the open MCAP chunk is closed and handed to the
  OS, and metadata.yaml is written at start (provisional). After SIGKILL the bag keeps everything
  up to the last flush; bagio (bag_info, play_bag) recovers it from its complete chunks.
"""
import argparse
import importlib
import re
import signal
import struct
import sys
import threading
import time
from typing import Dict, List, Optional, Tuple

from excavator_bags.bagio import BagError, BagWriter, qos_dict
from excavator_common.diagnostics import Diagnostics
from excavator_common.health import ERROR, OK, Status, WARN
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks, UnsupportedEventTypeError
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String

DEFAULT_TOPICS = ['/clock', '/joint_states', '/sim/payload', '/truck/pose', '/teleop/command',
                  '/effort_controller/commands', '/demo/marker']
MARKER_TOPIC = '/demo/marker'
CLOCK_TOPIC = '/clock'
EXCLUDED_FROM_ALL = {'/rosout', '/parameter_events'}
HEAVY_TYPES = {'sensor_msgs/msg/Image', 'sensor_msgs/msg/PointCloud2',
               'sensor_msgs/msg/CompressedImage'}
MARKER_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)


def import_msg(msgtype: str):
    """'pkg/msg/Name' -> the rclpy message class; raises ImportError with the reason."""
    parts = msgtype.split('/')
    if len(parts) != 3:
        raise ImportError(f'{msgtype!r} is not a package/msg/Name type')
    try:
        return getattr(importlib.import_module(f'{parts[0]}.{parts[1]}'), parts[2])
    except (ImportError, AttributeError) as exc:
        raise ImportError(f'{msgtype} is not importable here ({exc}); source the workspace '
                          'that builds it (scripts/env.sh)') from None


def split_ros_args(argv: List[str]) -> Tuple[List[str], List[str]]:
    """(our arguments, [argv0, '--ros-args', ...]) split at '--ros-args'.

    Not rclpy's remove_ros_args: it would also take `OLD:=NEW` (our --remap values) for a
    deprecated ROS remapping rule.
    """
    argv = list(argv)
    if '--ros-args' in argv:
        i = argv.index('--ros-args')
        return argv[1:i], argv[:1] + argv[i:]
    return argv[1:], argv[:1]


def clock_stamp_ns(raw: bytes) -> int:
    """Sim time [ns] in a serialized rosgraph_msgs/Clock (CDR: 4-byte header, sec, nanosec)."""
    fmt = '<iI' if raw[1] & 1 else '>iI'
    sec, nanosec = struct.unpack_from(fmt, raw, 4)
    return sec * 1_000_000_000 + nanosec


def offered_qos(info) -> dict:
    """A publisher's QoS (rclpy TopicEndpointInfo) as a rosbag2 offered_qos_profiles entry."""
    q = info.qos_profile
    return qos_dict(
        reliability='best_effort' if q.reliability == ReliabilityPolicy.BEST_EFFORT
        else 'reliable',
        durability='transient_local' if q.durability == DurabilityPolicy.TRANSIENT_LOCAL
        else 'volatile',
        depth=q.depth,
        history='keep_all' if q.history == HistoryPolicy.KEEP_ALL else 'keep_last')


def subscription_qos(infos, msgtype: str) -> QoSProfile:
    """Compatible with every publisher now on the topic, with a deep queue."""
    best_effort = any(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in infos)
    latched = bool(infos) and all(
        i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=100 if msgtype in HEAVY_TYPES else 2000,
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


class Recorder(Node):
    """Subscribes (raw) to the wanted topics and writes each message into the bag."""

    def __init__(self, out: str, topics: Optional[List[str]], record_all: bool, zstd: bool,
                 wall_time: bool, flush_period: float, rescan_period: float,
                 exclude: Optional[str] = None):
        super().__init__('record_demo')
        self.exclude = re.compile(exclude) if exclude else None
        # With --all and no topics named, the defaults are only what --all takes (so that
        # --exclude-regex can leave one of them out).
        named = topics or ([] if record_all else DEFAULT_TOPICS)
        self.wanted = {t if t.startswith('/') else '/' + t for t in named} | {MARKER_TOPIC}
        self.record_all = record_all
        self.wall_time = wall_time
        self.writer = BagWriter(out, zstd=zstd, custom_data={'recorder': 'record_demo',
                                                             'time': 'wall' if wall_time
                                                             else 'sim (receive time)'})
        self.received: Dict[str, int] = {}
        self.written: Dict[str, int] = {}
        self.failed: Dict[str, int] = {}
        self.lost: Dict[str, int] = {}
        self.types: Dict[str, str] = {}
        self.seen = set()                   # topics with a message taken
        self.subs = {}
        self.refused: Dict[str, str] = {}   # topic: why it is not recorded (said once)
        self.now_ns: Optional[int] = None   # sim time: the latest /clock taken
        self.first_ns: Optional[int] = None
        self.pending: List[tuple] = []      # (topic, data) taken before the first /clock
        self.backjumps = 0
        self._warned: Dict[str, float] = {}
        self.started = time.monotonic()
        # /diagnostics: what was lost or not written (ERROR: the bag misses data), what is not
        # recorded or held for want of /clock (WARN), and the time a write takes (wall).
        self.diag = Diagnostics(self)
        self.write_time = self.diag.latency('write time per message', warn_s=0.01, error_s=0.1)
        self.diag.add(self._health)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.marker_pub = self.create_publisher(String, MARKER_TOPIC, MARKER_QOS)
        if not wall_time:
            self._subscribe(CLOCK_TOPIC, 'rosgraph_msgs/msg/Clock',
                            QoSProfile(depth=2000, reliability=ReliabilityPolicy.RELIABLE), [])
        self._subscribe(MARKER_TOPIC, 'std_msgs/msg/String', MARKER_QOS,
                        [qos_dict(depth=MARKER_QOS.depth)])
        self.rescan()
        self.create_timer(rescan_period, self.rescan, clock=steady)
        self.create_timer(flush_period, self.flush, clock=steady)
        self.get_logger().info(
            f'recording to {self.writer.path} ({"zstd " if zstd else ""}MCAP, '
            f'{"wall" if wall_time else "sim"} time): '
            + ('every topic' if record_all else ', '.join(sorted(self.wanted))))

    # --- the graph -------------------------------------------------------------------------
    def _want(self, topic: str) -> bool:
        if topic in self.wanted:
            return True
        return self.record_all and topic not in EXCLUDED_FROM_ALL and not any(
            part.startswith('_') for part in topic.split('/')) and not (
            self.exclude and self.exclude.search(topic))

    def rescan(self) -> None:
        """Subscribe to wanted topics that have a publisher now."""
        try:
            for topic, types in self.get_topic_names_and_types():
                if topic == CLOCK_TOPIC and topic in self.subs:
                    self._adapt_clock()
                    continue
                if topic in self.subs:
                    continue
                if not self._want(topic) or topic in self.refused:
                    continue
                if len(types) != 1:
                    self._refuse(topic, f'it has several types {types}; record it alone')
                    continue
                infos = self.get_publishers_info_by_topic(topic)
                if not infos:
                    continue  # only subscribers so far: wait for a publisher, adopt its QoS
                self._subscribe(topic, types[0], subscription_qos(infos, types[0]),
                                [offered_qos(i) for i in infos])
        except Exception as exc:  # noqa: BLE001 - a timer callback must not end the recorder
            self._warn('rescan', f'graph scan failed: {exc}')

    def _adapt_clock(self) -> None:
        """A best-effort /clock publisher cannot serve our reliable subscription: follow it."""
        sub = self.subs[CLOCK_TOPIC]
        if sub.qos_profile.reliability != ReliabilityPolicy.RELIABLE:
            return
        infos = self.get_publishers_info_by_topic(CLOCK_TOPIC)
        if any(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in infos):
            self.destroy_subscription(sub)
            del self.subs[CLOCK_TOPIC]
            self._subscribe(CLOCK_TOPIC, 'rosgraph_msgs/msg/Clock',
                            subscription_qos(infos, 'rosgraph_msgs/msg/Clock'), [])

    def _refuse(self, topic: str, why: str) -> None:
        self.refused[topic] = why
        self.get_logger().warning(f'not recording {topic}: {why}')

    def _add_to_bag(self, topic: str, msgtype: str, offered: List[dict]) -> bool:
        try:
            self.writer.add_topic(topic, msgtype, qos=offered)
        except BagError as exc:
            self._refuse(topic, str(exc))
            return False
        self.types[topic] = msgtype
        for box in (self.received, self.written, self.failed, self.lost):
            box.setdefault(topic, 0)
        return True

    def _subscribe(self, topic: str, msgtype: str, qos: QoSProfile, offered: List[dict]) -> None:
        try:
            msg_cls = import_msg(msgtype)
        except ImportError as exc:
            self._refuse(topic, str(exc))
            return
        # /clock is taken from the start (it is the time axis); it is added to the bag with its
        # first message, when its publisher (and so its offered QoS) is known.
        if topic != CLOCK_TOPIC and not self._add_to_bag(topic, msgtype, offered):
            return
        callback = self._on_clock if topic == CLOCK_TOPIC else self._on_message(topic)
        lost = SubscriptionEventCallbacks(message_lost=self._on_lost(topic))
        try:
            self.subs[topic] = self.create_subscription(msg_cls, topic, callback, qos, raw=True,
                                                        event_callbacks=lost)
        except UnsupportedEventTypeError:
            self.subs[topic] = self.create_subscription(msg_cls, topic, callback, qos, raw=True)
        if topic in self.types or topic == CLOCK_TOPIC:
            self.get_logger().info(
                f'recording {topic} [{msgtype}] '
                f'{qos.reliability.name.lower()}/{qos.durability.name.lower()}')

    # --- messages ----------------------------------------------------------------------------
    def _on_lost(self, topic: str):
        def callback(info) -> None:
            if topic not in self.seen:
                # Samples the publisher sent before we matched: not part of the recording.
                return
            self.lost[topic] = self.lost.get(topic, 0) + info.total_count_change
            self._warn(f'lost {topic}', f'DDS reports {self.lost[topic]} messages of {topic} '
                       f'lost since the first one was recorded: {self._why_lost()}')
        return callback

    @staticmethod
    def _why_lost() -> str:
        """Why DDS could not deliver, in a sentence (discovery does not tell a subscriber the
        publisher's history depth, so it cannot be named)."""
        return ('the publisher keeps only its last few messages (its QoS history depth) for a '
                'subscriber that falls behind, and this recorder was held up longer than that '
                '(a busy machine?); a deeper publisher history keeps them')

    def _on_clock(self, data: bytes) -> None:
        try:
            self._take_clock(data)
        except Exception as exc:  # noqa: BLE001 - a callback must not end the recorder
            self._warn('clock cb', f'/clock handling failed: {exc!r}')

    def _take_clock(self, data: bytes) -> None:
        self.seen.add(CLOCK_TOPIC)
        try:
            t = clock_stamp_ns(data)
        except (struct.error, IndexError):
            self._warn('clock', 'a /clock message that does not parse; ignored for the time')
            t = self.now_ns
        if t is not None and self.now_ns is not None and t < self.now_ns:
            self.backjumps += 1
            self._warn('backjump', f'sim time jumped back from {self.now_ns * 1e-9:.3f} s to '
                       f'{t * 1e-9:.3f} s (a sim reset?): the times in the bag jump back too; '
                       'record one demonstration per bag')
        if t is not None:
            self.now_ns = t
            if self.first_ns is None:
                self.first_ns = t
        if CLOCK_TOPIC not in self.types and self._want(CLOCK_TOPIC) \
                and CLOCK_TOPIC not in self.refused:
            self._add_to_bag(CLOCK_TOPIC, 'rosgraph_msgs/msg/Clock', [
                offered_qos(i) for i in self.get_publishers_info_by_topic(CLOCK_TOPIC)])
        if CLOCK_TOPIC in self.types:
            self._store(CLOCK_TOPIC, data)
        if self.pending and self.now_ns is not None:
            held, self.pending = self.pending, []
            for topic, raw in held:
                self._write(topic, raw, self.now_ns)

    def _on_message(self, topic: str):
        def callback(data: bytes) -> None:
            self._store(topic, data)
        return callback

    def _store(self, topic: str, data: bytes) -> None:
        self.seen.add(topic)
        self.received[topic] += 1
        if self.wall_time:
            self._write(topic, data, time.time_ns())
        elif self.now_ns is None:
            self.pending.append((topic, data))
        else:
            self._write(topic, data, self.now_ns)

    def _write(self, topic: str, data: bytes, t: int) -> None:
        began = time.monotonic()
        try:
            self.writer.write(topic, t, data)
            self.written[topic] += 1
            self.write_time.add(time.monotonic() - began)
        except Exception as exc:  # noqa: BLE001 - a full disk must not end the callback loop
            self.failed[topic] += 1
            self._warn(f'write {topic}', f'writing {topic} failed: {exc}')

    def flush(self) -> None:
        try:
            self.writer.flush()
        except Exception as exc:  # noqa: BLE001 - keep recording; the failure is reported
            self._warn('flush', f'flushing the bag failed: {exc}')
        if self.pending and not self.wall_time and time.monotonic() - self.started > 5.0:
            self._warn('noclock', f'no /clock after {time.monotonic() - self.started:.0f} s: '
                       f'{len(self.pending)} messages held; is the simulator running on this '
                       'ROS_DOMAIN_ID? (--wall-time records without it)', period=10.0)

    def _health(self, now: float) -> Status:
        """ERROR when the bag misses messages of a reliable topic (lost in DDS, or a write
        failed); WARN when it misses those of best-effort topics (their publishers allow the
        loss), when a topic is refused, or messages wait for a first /clock."""
        lost = {t: n for t, n in self.lost.items() if n}
        soft = sum(n for t, n in lost.items() if t in self.subs and
                   self.subs[t].qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT)
        hard = sum(lost.values()) - soft
        failed = sum(self.failed.values())
        values = {'received': str(sum(self.received.values())),
                  'written': str(sum(self.written.values())), 'lost': str(hard + soft),
                  'failed': str(failed), 'held for /clock': str(len(self.pending)),
                  'not recorded': str(len(self.refused))}
        if lost:
            values['lost by topic'] = ', '.join(f'{t} {n}' for t, n in sorted(lost.items()))
        if hard or failed:
            return Status(ERROR, 'recording', f'{hard} messages of reliable topics lost in '
                          f'DDS, {failed} not written: the bag misses them', values)
        if soft:
            return Status(WARN, 'recording', f'{soft} messages of best-effort topics lost in '
                          'DDS (their publishers allow it): the bag misses them', values)
        if self.pending and time.monotonic() - self.started > 5.0:
            return Status(WARN, 'recording', f'{len(self.pending)} messages held: no /clock '
                          'yet', values)
        if self.refused:
            return Status(WARN, 'recording', 'not recording ' + ', '.join(
                f'{t} ({why})' for t, why in sorted(self.refused.items())), values)
        return Status(OK, 'recording', f'{values["written"]} messages written', values)

    def _warn(self, key: str, text: str, period: float = 2.0) -> None:
        now = time.monotonic()
        if now - self._warned.get(key, -1e9) >= period:
            self._warned[key] = now
            self.get_logger().warning(text)

    # --- start and stop ----------------------------------------------------------------------
    def marker(self, text: str) -> None:
        self.marker_pub.publish(String(data=text))

    def close(self) -> str:
        """Write what is held, close the bag; return the report table."""
        if self.pending:
            t = time.time_ns() if self.now_ns is None else self.now_ns
            held, self.pending = self.pending, []
            for topic, raw in held:
                self._write(topic, raw, t)
            if self.now_ns is None and not self.wall_time:
                self.get_logger().warning('no /clock was received: the messages were written '
                                          'with the wall time of the stop')
        self.writer.close()
        return self.report()

    def report(self) -> str:
        width = max([len(t) for t in self.types] + [5])
        twidth = max([len(t) for t in self.types.values()] + [4])
        total = sum(self.written.values())
        span = ((self.now_ns - self.first_ns) * 1e-9
                if self.now_ns is not None and self.first_ns is not None else 0.0)
        lines = [f'record_demo: closed {self.writer.path}: {total} messages, '
                 f'{span:.2f} s of sim time, {time.monotonic() - self.started:.1f} s of wall time',
                 f'{"topic":{width}s}  {"type":{twidth}s}  {"received":>9s}  {"written":>9s}  '
                 f'{"failed":>6s}  {"lost":>5s}']
        for topic in sorted(self.types):
            lines.append(f'{topic:{width}s}  {self.types[topic]:{twidth}s}  '
                         f'{self.received[topic]:9d}  {self.written[topic]:9d}  '
                         f'{self.failed[topic]:6d}  {self.lost[topic]:5d}')
        lost = {t: n for t, n in self.lost.items() if n}
        if lost:
            lines.append('lost: ' + ', '.join(f'{n} of {t}' for t, n in sorted(lost.items()))
                         + ' were published but never delivered (DDS says so): '
                         + self._why_lost())
        if self.backjumps:
            lines.append(f'sim time jumped back {self.backjumps} times (sim resets?): the '
                         'times in the bag jump back too')
        missing = sorted(t for t in self.wanted if t not in self.types)
        if missing:
            lines.append('not recorded: ' + ', '.join(
                f'{t} ({self.refused.get(t, "no publisher appeared")})' for t in missing))
        return '\n'.join(lines)


def main(args=None) -> int:
    argv, ros_args = split_ros_args(sys.argv if args is None else args)
    parser = argparse.ArgumentParser(
        prog='record_demo', description='Record topics into a new rosbag2 bag (MCAP), byte for '
        'byte, stamped with sim time; Ctrl-C or SIGTERM closes it and prints the counts.')
    parser.add_argument('out', help='the bag directory to create (must not exist)')
    parser.add_argument('topics', nargs='*', help='topics to record (default: '
                        + ' '.join(DEFAULT_TOPICS) + '); /demo/marker is always recorded')
    parser.add_argument('--all', action='store_true', dest='record_all',
                        help='record every topic (except /rosout, /parameter_events, hidden)')
    parser.add_argument('--exclude-regex', default=None, metavar='RE',
                        help='with --all: leave out the topics this regular expression matches '
                        "(searched in the name, e.g. '/compressed$')")
    parser.add_argument('--zstd', action='store_true', help='zstd-compress the MCAP chunks')
    parser.add_argument('--wall-time', action='store_true',
                        help='stamp with the system clock instead of /clock (sim time)')
    parser.add_argument('--flush-period', type=float, default=0.2,
                        help='[s] wall time between flushes to disk: what a SIGKILL can lose')
    parser.add_argument('--rescan-period', type=float, default=1.0,
                        help='[s] wall time between scans of the graph for new topics')
    ns = parser.parse_args(argv)
    if ns.exclude_regex is not None:
        try:
            re.compile(ns.exclude_regex)
        except re.error as exc:
            parser.error(f'--exclude-regex {ns.exclude_regex!r} is not a regular expression: '
                         f'{exc}')
    for name in ('flush_period', 'rescan_period'):
        if not 0.01 <= getattr(ns, name) <= 60.0:
            parser.error(f'--{name.replace("_", "-")} must be within [0.01, 60] s')
    # rclpy's own handlers would shut the context down at once; the recorder still has to
    # publish the stop marker and close the bag, so it handles SIGINT and SIGTERM itself.
    rclpy.init(args=ros_args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        node = Recorder(ns.out, ns.topics, ns.record_all, ns.zstd, ns.wall_time,
                        ns.flush_period, ns.rescan_period, ns.exclude_regex)
    except BagError as exc:
        print(f'record_demo: {exc}', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    rc = 0
    try:
        deadline = time.monotonic() + 3.0  # our own marker subscription must hear 'start'
        while node.marker_pub.get_subscription_count() < 1 and time.monotonic() < deadline \
                and not stop.is_set():
            executor.spin_once(timeout_sec=0.02)
        node.marker('start')
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
        seen = node.received.get(MARKER_TOPIC, 0)
        node.marker('stop')
        deadline = time.monotonic() + 2.0
        while node.received.get(MARKER_TOPIC, 0) <= seen and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.02)
        drain = time.monotonic() + 0.3  # take what DDS has already delivered
        while time.monotonic() < drain:
            executor.spin_once(timeout_sec=0.02)
    except Exception as exc:  # noqa: BLE001 - close the bag whatever went wrong
        print(f'record_demo: stopped by an error: {exc!r}', file=sys.stderr)
        rc = 1
    finally:
        try:
            print(node.close(), flush=True)
        except Exception as exc:  # noqa: BLE001 - say so; the flushed chunks are recoverable
            print(f'record_demo: closing {ns.out} failed: {exc}; bag_info recovers the '
                  'flushed part', file=sys.stderr)
            rc = 1
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return rc


if __name__ == '__main__':
    raise SystemExit(main())
