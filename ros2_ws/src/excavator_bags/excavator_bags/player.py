"""play_bag: publish a bag's messages with their recorded timing, byte for byte, and /clock.

    play_bag BAG [--rate R] [--topics T ...] [--remap OLD:=NEW ...] [--no-clock] [--loop]
                 [--clock-rate HZ] [--delay S] [--wait-for-subscribers S] [--strict]

Design:
- Bytes: every message is published as the serialized CDR read from the bag (rclpy publishes
  bytes as they are), on a publisher of the recorded type, so that a subscriber gets the same
  type and content as the recorder did. One caveat, from Fast DDS: between processes it pads a
  serialized message with 0-3 zero bytes to a multiple of 4 bytes. Messages that reached the
  recorder from another process are stored padded and arrive exactly as stored; a message the
  recorder took inside its own process (its start/stop markers) is stored unpadded and arrives
  with that padding added (same CDR content; it deserializes to the same message).
- Timing: message i goes out at wall time start + (t_i - t_0) / rate, where t are the bag's
  timestamps (record_demo: receive time in sim time), in time order.
- /clock: if the bag holds /clock (record_demo records it), the recorded /clock messages are
  played like any topic: the clock a node sees on replay is the one it saw live, message for
  message (also when --topics leaves /clock out). Otherwise /clock is made from the bag's time
  axis at --clock-rate Hz (of bag time), like `ros2 bag play --clock`. --no-clock publishes no
  /clock at all (neither kind).
- QoS: per topic from the bag's offered_qos_profiles (best effort if any recorded publisher was,
  transient local only if all were, the recorded depth for latched topics). A bag without QoS
  gets sensor-data QoS for scans, images, camera infos and point clouds, and reliable otherwise.
- --loop plays again from the start (sim time then jumps back, as with `ros2 bag play -l`).
- Ctrl-C or SIGTERM stops at once. At the end, reliable publishers wait (up to 2 s) until every
  subscriber has acknowledged what was sent, so that the last messages are not lost.
"""
import argparse
import signal
import sys
import threading
import time
from typing import Dict, List

from excavator_bags.bagio import BagError, open_bag
from excavator_bags.recorder import import_msg, split_ros_args
from excavator_common.diagnostics import Diagnostics
import rclpy
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data, QoSProfile
from rclpy.qos import ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock

SENSOR_TYPES = {'sensor_msgs/msg/LaserScan', 'sensor_msgs/msg/Image',
                'sensor_msgs/msg/CameraInfo', 'sensor_msgs/msg/PointCloud2',
                'sensor_msgs/msg/CompressedImage'}


FIRST_ACK_TIMEOUT = 5.0  # [s] of wall time for a reliable topic's first message to be acked


def playback_qos(profiles: List[dict], msgtype: str) -> QoSProfile:
    """QoS that offers what the recorded publishers offered."""
    if not profiles:
        if msgtype in SENSOR_TYPES:
            return qos_profile_sensor_data
        return QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    best_effort = any(p.get('reliability') == 'best_effort' for p in profiles)
    latched = all(p.get('durability') == 'transient_local' for p in profiles)
    depth = max(int(p.get('depth') or 1) for p in profiles)
    # A reliable writer keeps only its history for a reader that lags: played at twice the
    # rate, /joint_states comes at 1000 a second, and a reader on a busy machine lagged more
    # than 100 (one was lost beside two busy loops). 1000 is a second of it, about 200 kB.
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth if latched else max(depth, 1000),
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def parse_remaps(items: List[str]) -> Dict[str, str]:
    out = {}
    for item in items:
        old, sep, new = item.partition(':=')
        if not sep or not old.startswith('/') or not new.startswith('/'):
            raise ValueError(f'--remap {item!r}: expected /OLD:=/NEW')
        out[old] = new
    return out


class Player(Node):
    """One publisher per played topic; the main thread paces and publishes."""

    def __init__(self, bag, topics: List[str], remaps: Dict[str, str], clock: str):
        super().__init__('play_bag')
        self.bag = bag
        self.topics = topics
        self.clock = clock  # 'recorded', 'generated' or 'none'
        self.pubs = {}
        self.out_names = {}
        self.sent: Dict[str, int] = {}
        self._acked_once = set()  # the publishers whose first message was acknowledged
        # /diagnostics (spun by a thread of its own, main): how late each message leaves
        # against the bag's timing (wall time at the playback rate).
        self.diag = Diagnostics(self)
        self.lateness = self.diag.latency('lateness against the bag timing', warn_s=0.01,
                                          error_s=0.1)
        for topic in topics:
            info = bag.topics[topic]
            msg_cls = import_msg(info.msgtype)
            name = remaps.get(topic, topic)
            qos = playback_qos(info.qos, info.msgtype)
            self.pubs[topic] = self.create_publisher(msg_cls, name, qos)
            self.out_names[topic] = name
            self.sent[topic] = 0
            self.get_logger().info(
                f'{topic}{" -> " + name if name != topic else ""} [{info.msgtype}] '
                f'{info.count} messages, {qos.reliability.name.lower()}/'
                f'{qos.durability.name.lower()}')
        self.clock_pub = None
        if clock == 'generated':
            self.clock_pub = self.create_publisher(Clock, remaps.get('/clock', '/clock'), 10)
            self.sent['/clock (generated)'] = 0

    def wait_for_subscribers(self, timeout: float, stop: threading.Event) -> List[str]:
        """Wait until each publisher has a subscriber; return the topics still without."""
        pubs = dict(self.pubs)
        if self.clock_pub is not None:
            pubs['/clock'] = self.clock_pub
        deadline = time.monotonic() + timeout
        while not stop.is_set():
            alone = [t for t, p in pubs.items() if p.get_subscription_count() < 1]
            if not alone or time.monotonic() >= deadline:
                return alone
            time.sleep(0.05)
        return []

    def play_once(self, rate: float, clock_period_ns: int, stop: threading.Event) -> bool:
        """Play the bag once; False if stopped."""
        t0 = self.bag.start_ns
        w0 = [time.monotonic()]  # wall time of t0; moved on by the first-message waits
        next_clock = t0

        def wait_until(t_ns: int) -> bool:
            delay = w0[0] + (t_ns - t0) * 1e-9 / rate - time.monotonic()
            self.lateness.add(max(0.0, -delay))
            return delay <= 0 or not stop.wait(delay)

        def published(pub) -> None:
            w0[0] += self._first_acked(pub)

        for msg in self.bag.messages(self.topics):
            if self.clock_pub is not None:
                while next_clock <= msg.timestamp:
                    if not wait_until(next_clock):
                        return False
                    self._publish_clock(next_clock)
                    published(self.clock_pub)
                    next_clock += clock_period_ns
            if not wait_until(msg.timestamp):
                return False
            self.pubs[msg.topic].publish(msg.data)
            published(self.pubs[msg.topic])
            self.sent[msg.topic] += 1
            if stop.is_set():
                return False
        return True

    def _first_acked(self, pub, timeout: float = FIRST_ACK_TIMEOUT) -> float:
        """After a reliable publisher's first message: wait until its subscribers acknowledged
        it, and return the wall time that took [s] (0 after the first). A subscriber matched
        on this side may not have matched this publisher yet; what it misses meanwhile is
        resent from the publisher's history, but only while it is still there: without this
        wait, on a busy machine, a reader lost the first /clock messages of a playback."""
        if pub in self._acked_once:
            return 0.0
        self._acked_once.add(pub)
        if pub.qos_profile.reliability != ReliabilityPolicy.RELIABLE:
            return 0.0
        began = time.monotonic()
        if not pub.wait_for_all_acked(Duration(nanoseconds=int(timeout * 1e9))):
            self.get_logger().warning(f'{pub.topic_name}: the first message was not '
                                      f'acknowledged within {timeout:g} s; playing on')
        return time.monotonic() - began

    def _publish_clock(self, t_ns: int) -> None:
        c = Clock()
        c.clock.sec, c.clock.nanosec = divmod(t_ns, 1_000_000_000)
        self.clock_pub.publish(c)
        self.sent['/clock (generated)'] += 1

    def settle(self, timeout: float = 2.0) -> None:
        """Let reliable subscribers acknowledge the last messages before the end."""
        deadline = time.monotonic() + timeout
        for pub in list(self.pubs.values()) + ([self.clock_pub] if self.clock_pub else []):
            if pub.qos_profile.reliability != ReliabilityPolicy.RELIABLE:
                continue
            left = deadline - time.monotonic()
            if left <= 0:
                break
            pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))

    def report(self) -> str:
        width = max(len(t) for t in list(self.sent) + ['topic'])
        lines = [f'{"topic":{width}s}  {"published":>9s}']
        lines += [f'{t:{width}s}  {n:9d}' for t, n in self.sent.items()]
        return '\n'.join(lines)


def _spin(executor: SingleThreadedExecutor) -> None:
    try:
        executor.spin()
    except Exception:  # noqa: BLE001 - the context goes away at shutdown
        pass


def main(args=None) -> int:
    argv, ros_args = split_ros_args(sys.argv if args is None else args)
    parser = argparse.ArgumentParser(
        prog='play_bag', description='Publish the messages of a bag with their recorded timing, '
        'byte for byte, and /clock (the recorded one, else one made from the bag times).')
    parser.add_argument('bag', help='bag directory (MCAP or sqlite3) or a .mcap/.db3 file')
    parser.add_argument('--rate', type=float, default=1.0, help='speed factor (2: twice as fast)')
    parser.add_argument('--topics', nargs='+', default=None, metavar='T',
                        help='play only these topics (default: all)')
    parser.add_argument('--remap', nargs='+', default=[], metavar='OLD:=NEW',
                        help='publish topic OLD on NEW')
    parser.add_argument('--no-clock', action='store_true', help='publish no /clock at all')
    parser.add_argument('--clock-rate', type=float, default=100.0,
                        help='[Hz of bag time] of the made /clock, for bags without /clock')
    parser.add_argument('--loop', action='store_true', help='play again and again')
    parser.add_argument('--delay', type=float, default=0.0,
                        help='[s] wait before playing (lets subscribers discover us)')
    parser.add_argument('--wait-for-subscribers', type=float, default=0.0, metavar='S',
                        help='[s] wait up to S for every publisher to have a subscriber')
    parser.add_argument('--strict', action='store_true',
                        help='refuse a bag that was not closed instead of recovering it')
    ns = parser.parse_args(argv)
    if not 1e-3 <= ns.rate <= 1e3:
        parser.error(f'--rate must be within [0.001, 1000], got {ns.rate}')
    if not 0.1 <= ns.clock_rate <= 10000:
        parser.error(f'--clock-rate must be within [0.1, 10000] Hz, got {ns.clock_rate}')
    try:
        remaps = parse_remaps(ns.remap)
        bag = open_bag(ns.bag, recover=not ns.strict)
    except (ValueError, BagError) as exc:
        print(f'play_bag: {exc}', file=sys.stderr)
        return 2
    for note in bag.notes:
        print(f'play_bag: warning: {note}', file=sys.stderr)
    try:
        topics = bag.check_topics(ns.topics)
    except BagError as exc:
        print(f'play_bag: {exc}', file=sys.stderr)
        return 2
    if ns.no_clock:
        clock = 'none'
        topics = [t for t in topics if t != '/clock']
    elif '/clock' in bag.topics:
        clock = 'recorded'
        if '/clock' not in topics:
            topics.append('/clock')
    else:
        clock = 'generated'
    if not bag.message_count:
        print(f'play_bag: {bag.path} holds no messages', file=sys.stderr)
        return 1
    # Own signal handling: stop between two messages, then end cleanly (see the recorder).
    rclpy.init(args=ros_args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    node = None
    executor = SingleThreadedExecutor()
    spinner = threading.Thread(target=_spin, args=(executor,), name='executor', daemon=True)
    rc = 0
    try:
        node = Player(bag, topics, remaps, clock)
        executor.add_node(node)  # its timers (/diagnostics); the main thread publishes
        spinner.start()
        if ns.delay > 0:
            stop.wait(ns.delay)
        if ns.wait_for_subscribers > 0:
            alone = node.wait_for_subscribers(ns.wait_for_subscribers, stop)
            if alone:
                node.get_logger().warning(f'no subscriber on {", ".join(alone)} after '
                                          f'{ns.wait_for_subscribers:.1f} s; playing anyway')
        node.get_logger().info(
            f'playing {bag.path}: {bag.message_count} messages, {bag.duration_ns * 1e-9:.2f} s '
            f'at rate {ns.rate:g}, /clock {clock}')
        while not stop.is_set():
            if not node.play_once(ns.rate, int(1e9 / ns.clock_rate), stop) or not ns.loop:
                break
        node.settle()
        print(node.report(), flush=True)
    except ImportError as exc:
        print(f'play_bag: {exc}', file=sys.stderr)
        rc = 2
    except BagError as exc:
        print(f'play_bag: {exc}', file=sys.stderr)
        rc = 1
    finally:
        bag.close()
        executor.shutdown()
        if spinner.is_alive():  # a thread left in rcl's wait aborts the exit
            spinner.join(timeout=2.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return rc


if __name__ == '__main__':
    raise SystemExit(main())
