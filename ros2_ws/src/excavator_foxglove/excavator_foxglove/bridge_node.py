"""foxglove_bridge: the running graph's topics over the Foxglove WebSocket protocol.

    scripts/start_foxglove.sh [--port 8765] [--topics REGEX ...]

Each topic with a publisher is advertised as a channel whose messages are the ROS 2 CDR bytes,
exactly as DDS delivered them (rclpy raw subscriptions), with the `ros2msg` schema that ros2 bag
writes into MCAP (built by excavator_bags.bagio, as the recorder's are): a live view shows what
a recorded bag shows, through the same decoders. The server is the maintained foxglove-sdk's
(Rust core, pinned in requirements.txt).

Design:
- Discovery: the graph is scanned every `rescan_period` [s] of wall time; new topics are
  advertised, topics whose last publisher left are unadvertised. A topic with several types, or
  a type without a definition here, is refused once, with the reason in the log.
- On demand: a topic is subscribed to in ROS only while a client subscribes to its channel
  (the server's callbacks wake the executor through a guard condition), so an idle bridge costs
  next to nothing. QoS follows the publishers (best effort if any is, transient local if all
  are, as the recorder does) with a shallow queue: a live view wants the newest message.
- Latched topics (/robot_description, /tf_static): their last messages are kept, and a client
  that subscribes while the ROS subscription already exists gets them sent to it alone.
- Time: messages carry their receive time on the node's clock: sim time under use_sim_time (the
  YAML sets it), so the stamps agree with /clock and with a bag's. With use_sim_time the server
  also has the Time capability and sends each /clock value to the clients.
- Shutdown: Ctrl-C or SIGTERM end the spin; stop() closes the channels and the server, and the
  log gets the number of messages forwarded per topic.
"""
import struct
import sys
import time
from typing import Dict, List, Optional

from excavator_bags.recorder import clock_stamp_ns, import_msg, subscription_qos
from excavator_common.diagnostics import Diagnostics
from excavator_common.health import OK, Status
from excavator_common.params import declare, Param
from excavator_common.spin import spin
import foxglove
from foxglove.websocket import Capability
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile

from .core import BagError, check_patterns, is_heavy, LatchedCache, MESSAGE_ENCODING
from .core import ros2msg_schema, SCHEMA_ENCODING, TopicFilter, Types, Watchers

CLOCK_TOPIC = '/clock'
MAX_LATCHED = 100  # messages kept per latched topic, at most


class _Listener:
    """The server's callbacks (on its own threads): note who watches, wake the executor."""

    def __init__(self, bridge: 'FoxgloveBridge'):
        self.bridge = bridge

    def on_subscribe(self, client, channel) -> None:
        self.bridge.watch(channel.topic, client.id)

    def on_unsubscribe(self, client, channel) -> None:
        self.bridge.unwatch(channel.topic, client.id)


class FoxgloveBridge(Node):
    """Advertises the graph's topics and forwards their CDR bytes to the WebSocket clients."""

    def __init__(self):
        super().__init__('foxglove_bridge')
        p = declare(self, [
            Param('port', 8765, 'WebSocket port; 0: any free port (the log says which)', '',
                  0, 65535, read_only=True),
            Param('address', '127.0.0.1', 'address to listen on; 0.0.0.0: every interface',
                  read_only=True),
            Param('topics', ['.*'], 'topics to serve: regular expressions, each matched '
                  'against whole names (/rosout, /parameter_events, hidden names never)',
                  read_only=True, check=check_patterns),
            Param('rescan_period', 1.0, 'wall time between scans of the graph for new and '
                  'gone topics', 's', 0.05, 60.0),
            Param('queue_depth', 10, 'ROS subscription queue of a topic', 'messages', 1, 1000,
                  read_only=True),
            Param('heavy_queue_depth', 2, 'ROS subscription queue of images and point clouds',
                  'messages', 1, 100, read_only=True),
            Param('client_backlog', 1024, 'messages queued per client before its oldest is '
                  'dropped', 'messages', 16, 100000, read_only=True),
            Param('server_name', 'excavator', 'the name the server gives its clients',
                  read_only=True),
        ])
        self.p = p
        self.filter = TopicFilter(p['topics'])
        self.sim_time = bool(self.get_parameter('use_sim_time').value)
        self.types = Types()
        self.watchers = Watchers()
        self.latched = LatchedCache()
        self.channels: Dict[str, foxglove.Channel] = {}
        self.msgtypes: Dict[str, str] = {}
        self.subs = {}
        self.refused: Dict[str, str] = {}
        self.forwarded: Dict[str, int] = {}
        # /diagnostics: the time each message takes into the server (wall), what was refused
        # or did not parse, and what is forwarded to how many clients.
        self.diag = Diagnostics(self)
        self.log_time = self.diag.latency('forward time per message', warn_s=0.005,
                                          error_s=0.05)
        self.refusals = self.diag.drops('topics refused', warn=1, word='refused')
        self.unparsed = self.diag.drops('/clock messages that do not parse', warn=1,
                                        word='ignored')
        self.diag.add(self._forwarding)
        self.fox = foxglove.Context()  # not the global one: this node's channels only
        self._wake = self.create_guard_condition(self.reconcile)
        try:
            self.server = foxglove.start_server(
                name=p['server_name'], host=p['address'], port=p['port'],
                capabilities=[Capability.Time] if self.sim_time else [],
                server_listener=_Listener(self), supported_encodings=[MESSAGE_ENCODING],
                context=self.fox, message_backlog_size=p['client_backlog'])
        except Exception as exc:  # noqa: BLE001 - the SDK raises its own kinds; say why, exit 2
            raise ValueError(f'cannot listen on {p["address"]}:{p["port"]}: {exc} (another '
                             'bridge on that port? --port 0 takes a free one)') from None
        self.url = f'ws://{p["address"]}:{self.server.port}'
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(p['rescan_period'], self.rescan, clock=steady)
        self.get_logger().info(
            f'listening on {self.url} ({"sim" if self.sim_time else "wall"} time, topics '
            f'{" ".join(self.filter.patterns)}); open it in Foxglove: Open connection, '
            'Foxglove WebSocket')

    # --- the server's threads ----------------------------------------------------------------
    def watch(self, topic: str, client: int) -> None:
        self.watchers.add(topic, client)
        channel = self.channels.get(topic)
        if channel is not None and topic in self.subs:
            for log_time, data in self.latched.kept(topic):
                channel.log(data, log_time=log_time, sink_id=client)
        self._wake_executor()

    def unwatch(self, topic: str, client: int) -> None:
        self.watchers.remove(topic, client)
        self._wake_executor()

    def _wake_executor(self) -> None:
        try:
            self._wake.trigger()
        except Exception:  # noqa: BLE001 - at shutdown the guard condition may be gone
            pass

    # --- the graph -----------------------------------------------------------------------------
    def rescan(self) -> None:
        """Advertise new topics, unadvertise gone ones, then (un)subscribe as watched."""
        try:
            for topic, types in self.get_topic_names_and_types():
                if topic in self.channels or topic in self.refused or not self.filter.wants(
                        topic):
                    continue
                if len(types) != 1:
                    self._refuse(topic, f'it has several types {types}')
                    continue
                if self.count_publishers(topic) == 0:
                    continue  # only subscribers so far: wait for a publisher, adopt its QoS
                self._advertise(topic, types[0])
            for topic in [t for t in self.channels if self.count_publishers(t) == 0]:
                self._unadvertise(topic)
            self.reconcile()
        except Exception as exc:  # noqa: BLE001 - a timer callback must not end the bridge
            self.get_logger().warning(f'graph scan failed: {exc!r}')

    def _advertise(self, topic: str, msgtype: str) -> None:
        try:
            name, text = ros2msg_schema(self.types, msgtype)
            import_msg(msgtype)
        except (BagError, ImportError) as exc:
            self._refuse(topic, str(exc))
            return
        schema = foxglove.Schema(name=name, encoding=SCHEMA_ENCODING, data=text.encode())
        self.channels[topic] = foxglove.Channel(topic, schema=schema,
                                                message_encoding=MESSAGE_ENCODING,
                                                context=self.fox)
        self.msgtypes[topic] = name
        self.forwarded.setdefault(topic, 0)
        self.get_logger().info(f'advertised {topic} [{name}]')

    def _unadvertise(self, topic: str) -> None:
        self._unsubscribe(topic)
        self.channels.pop(topic).close()
        self.get_logger().info(f'unadvertised {topic}: no publisher left')

    def _refuse(self, topic: str, why: str) -> None:
        self.refused[topic] = why
        self.refusals.add(f'{topic}: {why}')
        self.get_logger().warning(f'not serving {topic}: {why}')

    def _needed(self, topic: str) -> bool:
        return (topic == CLOCK_TOPIC and self.sim_time) or topic in self.watchers.watched()

    def reconcile(self) -> None:
        """Subscribe to what clients watch (and /clock under sim time); drop the rest."""
        topics = set(self.channels) | ({CLOCK_TOPIC} if self.sim_time else set())
        for topic in topics:
            needed = self._needed(topic)
            if needed and topic not in self.subs:
                self._subscribe(topic)
            elif not needed and topic in self.subs:
                self._unsubscribe(topic)

    def _subscribe(self, topic: str) -> None:
        infos = self.get_publishers_info_by_topic(topic)
        if not infos:
            return
        msgtype = self.msgtypes.get(topic) or infos[0].topic_type
        try:
            msg_cls = import_msg(msgtype)
        except ImportError as exc:
            self._refuse(topic, str(exc))
            return
        base = subscription_qos(infos, msgtype)
        depth = self.p['heavy_queue_depth'] if is_heavy(msgtype) else self.p['queue_depth']
        latched = base.durability == DurabilityPolicy.TRANSIENT_LOCAL
        if latched:
            # Every publisher's history must fit, and be kept for later clients.
            keep = min(MAX_LATCHED, sum(max(1, i.qos_profile.depth) for i in infos))
            depth = max(depth, keep)
            self.latched.latch(topic, keep)
        qos = QoSProfile(history=base.history, depth=depth, reliability=base.reliability,
                         durability=base.durability)
        callback = (self._on_clock if topic == CLOCK_TOPIC and self.sim_time
                    else self._forwarder(topic))
        self.subs[topic] = self.create_subscription(msg_cls, topic, callback, qos, raw=True)
        self.get_logger().info(
            f'subscribed to {topic} ({qos.reliability.name.lower()}/'
            f'{qos.durability.name.lower()}, depth {depth})')

    def _unsubscribe(self, topic: str) -> None:
        sub = self.subs.pop(topic, None)
        if sub is not None:
            self.destroy_subscription(sub)
            self.latched.forget(topic)
            self.get_logger().info(f'unsubscribed from {topic}: no client watches it')

    # --- messages ------------------------------------------------------------------------------
    def _forwarder(self, topic: str):
        channel = self.channels[topic]

        def callback(data: bytes) -> None:
            began = time.monotonic()
            t = self.get_clock().now().nanoseconds
            self.latched.keep(topic, t, data)
            channel.log(data, log_time=t)
            self.forwarded[topic] += 1
            self.log_time.add(time.monotonic() - began)
        return callback

    def _on_clock(self, data: bytes) -> None:
        """Sim time for the clients (Time capability), and /clock itself if it is watched."""
        try:
            t = clock_stamp_ns(data)
        except (struct.error, IndexError) as exc:
            self.unparsed.add(str(exc))
            self.get_logger().warning(f'a /clock message that does not parse: {exc}')
            return
        self.server.broadcast_time(t)
        channel = self.channels.get(CLOCK_TOPIC)
        if channel is not None and CLOCK_TOPIC in self.watchers.watched():
            channel.log(data, log_time=t)
            self.forwarded[CLOCK_TOPIC] += 1

    def _forwarding(self, now: float) -> Status:
        watched = sorted(self.watchers.watched())
        values = {'advertised': str(len(self.channels)), 'subscribed': str(len(self.subs)),
                  'forwarded': str(sum(self.forwarded.values()))}
        return Status(OK, 'forwarding', f'{len(self.channels)} topics advertised, '
                      f'{len(watched)} watched by clients', values)

    # --- the end -------------------------------------------------------------------------------
    def counts(self) -> List[str]:
        return [f'{t} {n}' for t, n in sorted(self.forwarded.items())]

    def stop(self) -> None:
        """Unadvertise everything and stop the server (spin calls this on Ctrl-C/SIGTERM)."""
        for channel in self.channels.values():
            channel.close()
        self.server.stop()
        # print, not the logger: after SIGTERM the context (and so /rosout) is already gone.
        print('foxglove_bridge: stopped; messages forwarded: '
              + (', '.join(self.counts()) or 'none'), file=sys.stderr, flush=True)


def main(args: Optional[List[str]] = None) -> None:
    spin(lambda: [FoxgloveBridge()], args=args, name='foxglove_bridge')


if __name__ == '__main__':
    main()
