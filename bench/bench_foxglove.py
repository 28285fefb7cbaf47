#!/usr/bin/env python3
"""The Foxglove bridge's cost at the graph's full rates, stereo images included.

    source scripts/env.sh && python bench/bench_foxglove.py [--seconds 20]

The whole simulator runs (scripts/start_sim.sh: physics, two lasers at 40 Hz, stereo 2 x
640x480 RGB at 10 Hz of sim time; and the state publisher's /tf when the workspace has it),
with the bridge (scripts/start_foxglove.sh) on a free port. This process also publishes two
probes stamped with the wall clock just before each publish: /bench/probe/small (a
std_msgs/Header, 100 Hz, reliable) and /bench/probe/image (a 640x480 rgb8 sensor_msgs/Image,
10 Hz, sensor-data QoS, like the stereo's). Three windows of --seconds [s] of wall time each:

1. the bridge with no client: what an idle bridge costs (it subscribes on demand);
2. one Foxglove client (tools/foxglove/live_client.mjs, Foxglove's own protocol client and
   decoders) subscribed to every topic: the bridge's CPU, and the latency from the probe's
   publish to its arrival at the client, decoded (DDS -> bridge -> WebSocket -> client);
   meanwhile a plain rclpy subscriber in another process takes the same probes: DDS alone;
3. the project's recorder (scripts/record_demo.sh --all, into a temporary bag) on the same
   topics, with no Foxglove client: the peer's CPU.

CPU is the process's user + system time from /proc/PID/stat over the window, in % of one
core (the bridge's server threads are in its process). Latencies are wall-clock differences
on one machine (one CLOCK_REALTIME), as p50 / p90 / p99 [ms]. Prints a markdown table.
"""
import argparse
import json
import os
from pathlib import Path
import platform
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / 'tests'))  # tests/graph.py: fresh_domain, ros_env, Script
PROBES = {'/bench/probe/small': 100.0, '/bench/probe/image': 10.0}  # [Hz] of wall time
CLIENT = ROOT / 'tools' / 'foxglove' / 'live_client.mjs'
TICKS = os.sysconf('SC_CLK_TCK')


def cpu_seconds(pid: int) -> float:
    """User + system CPU time [s] of a process, threads included."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS


def cpu_percent(pid: int, seconds: float) -> float:
    """% of one core that process `pid` used over `seconds` of wall time."""
    c0, t0 = cpu_seconds(pid), time.monotonic()
    while time.monotonic() - t0 < seconds:
        time.sleep(0.1)
    return 100.0 * (cpu_seconds(pid) - c0) / (time.monotonic() - t0)


def percentiles(values) -> dict:
    v = sorted(values)
    if not v:
        return {'p50_ms': None, 'p90_ms': None, 'p99_ms': None, 'samples': 0}
    pick = lambda q: v[min(len(v) - 1, int(q * len(v)))]  # noqa: E731
    return {'p50_ms': pick(0.5), 'p90_ms': pick(0.9), 'p99_ms': pick(0.99), 'samples': len(v)}


def probe_qos(topic: str):
    from excavator_common.qos import RELIABLE, SENSOR
    return SENSOR if topic.endswith('image') else RELIABLE


def probe_listener(seconds: float) -> int:
    """DDS only: take the probes raw in this process; print their latencies as JSON."""
    import rclpy
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import Image
    from std_msgs.msg import Header
    rclpy.init()
    node = rclpy.create_node('bench_probe_listener')
    lat = {t: [] for t in PROBES}

    def taker(topic, cls):
        def callback(raw):
            arrived = time.time_ns()
            msg = deserialize_message(raw, cls)
            stamp = msg.stamp if cls is Header else msg.header.stamp
            lat[topic].append((arrived - (stamp.sec * 10**9 + stamp.nanosec)) * 1e-6)
        return callback
    for topic in PROBES:
        cls = Image if topic.endswith('image') else Header
        node.create_subscription(cls, topic, taker(topic, cls), probe_qos(topic), raw=True)
    end = None
    while end is None or time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
        if end is None and any(lat.values()):
            end = time.monotonic() + seconds
    print(json.dumps({t: percentiles(v) for t, v in lat.items()}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


class Probes:
    """Publishes the wall-stamped probes from a thread of this process."""

    def __init__(self, listener):
        from sensor_msgs.msg import Image
        from std_msgs.msg import Header
        self.node = listener.node
        self.small = self.node.create_publisher(Header, '/bench/probe/small',
                                                probe_qos('/bench/probe/small'))
        self.image_pub = self.node.create_publisher(Image, '/bench/probe/image',
                                                    probe_qos('/bench/probe/image'))
        self.image = Image(height=480, width=640, encoding='rgb8', step=640 * 3,
                           data=bytes(640 * 480 * 3))
        self.image.header.frame_id = 'bench'
        self.header_cls = Header
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    @staticmethod
    def _stamp(msg) -> None:
        sec, nsec = divmod(time.time_ns(), 10**9)
        msg.sec, msg.nanosec = sec, nsec

    def _run(self) -> None:
        k = 0
        period = 1.0 / PROBES['/bench/probe/small']
        every = int(PROBES['/bench/probe/small'] / PROBES['/bench/probe/image'])
        next_t = time.monotonic()
        while not self._stop.is_set():
            header = self.header_cls(frame_id='bench')
            self._stamp(header.stamp)
            self.small.publish(header)
            if k % every == 0:
                self._stamp(self.image.header.stamp)
                self.image_pub.publish(self.image)
            k += 1
            next_t += period
            self._stop.wait(max(0.0, next_t - time.monotonic()))

    def stop(self) -> None:
        self._stop.set()
        self.thread.join(2.0)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=20.0, help='[s] wall time per window')
    parser.add_argument('--probe-listener', type=float, default=None, help=argparse.SUPPRESS)
    ns = parser.parse_args()
    if ns.probe_listener is not None:
        return probe_listener(ns.probe_listener)

    from excavator_common.timeutil import stamp_s
    from graph import fresh_domain, Listener, ros_env, Script
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    node = shutil.which('node')
    if not node or not (CLIENT.parent / 'node_modules').is_dir():
        print('bench_foxglove: needs Node.js and tools/foxglove/node_modules (scripts/setup.sh)',
              file=sys.stderr)
        return 2
    domain = fresh_domain()
    env = ros_env(domain)
    tmp = Path(tempfile.mkdtemp(prefix='bench_foxglove_'))
    listener = Listener('bench_foxglove', domain)
    listener.record(Clock, '/clock', QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE),
                    keep=1)
    scripts = [Script(['start_sim.sh'], env, tmp / 'sim.log')]
    if (ROOT / 'scripts' / 'start_state_publisher.sh').exists():
        scripts.append(Script(['start_state_publisher.sh'], env, tmp / 'state_publisher.log'))
    bridge = Script(['start_foxglove.sh', '--port', '0'], env, tmp / 'bridge.log')
    scripts.append(bridge)
    probes = None
    rows, notes = [], []

    def sim_rtf(seconds_wall: float, fn):
        """Run fn(); return (fn's result, sim seconds / wall seconds meanwhile)."""
        s0, w0 = listener.sim_now(), time.monotonic()
        out = fn()
        return out, (listener.sim_now() - s0) / (time.monotonic() - w0)

    try:
        listener.wait_for(lambda: listener.get('/clock') and stamp_s(
            listener.get('/clock')[-1].clock) > 1.0, 180.0, 'the simulator\n'
            + scripts[0].output()[-2000:])
        probes = Probes(listener)
        want = ['/stereo/left/image_raw', '/stereo/right/image_raw', '/scan/upper',
                '/joint_states', '/bench/probe/small', '/bench/probe/image']
        listener.wait_for(lambda: all(f'advertised {t} ' in bridge.output() for t in want), 90.0,
                          f'the bridge to advertise {want}\n{bridge.output()[-2000:]}')
        port = bridge.output().split('listening on ws://127.0.0.1:')[1].split(' ')[0]
        url = f'ws://127.0.0.1:{port}'
        pid = bridge.proc.pid

        # 1. idle
        idle, rtf = sim_rtf(ns.seconds, lambda: cpu_percent(pid, ns.seconds))
        rows.append(('bridge, no client (it subscribes on demand)', idle, None, None, rtf))

        # 2. one client on every topic, and DDS alone meanwhile
        client = subprocess.Popen(
            [node, str(CLIENT), '--url', url, '--all-topics', '--seconds', str(ns.seconds),
             '--timeout', str(int(ns.seconds + 120)), '--latency', '/bench/probe/small',
             '--latency', '/bench/probe/image'], stdout=subprocess.PIPE, text=True,
            cwd=CLIENT.parent)
        dds = subprocess.Popen([sys.executable, __file__, '--probe-listener', str(ns.seconds)],
                               stdout=subprocess.PIPE, text=True, env=env)
        listener.wait_for(lambda: bridge.output().count('subscribed to ') >= len(want), 60.0,
                          'the bridge to subscribe for the client')
        busy, rtf = sim_rtf(ns.seconds, lambda: cpu_percent(pid, ns.seconds))
        out, _ = client.communicate(timeout=ns.seconds + 150)
        report = json.loads(out.strip().splitlines()[-1])
        dds_out, _ = dds.communicate(timeout=ns.seconds + 60)
        dds_lat = json.loads(dds_out.strip().splitlines()[-1])
        lat = report.get('latency', {})
        total = sum(t['bytes'] for t in lat.values()) / max(report.get('seconds', 1), 1e-9)
        shown = ('/joint_states', '/stereo/left/image_raw', '/scan/upper', '/bench/probe/small',
                 '/bench/probe/image')
        rates = {t: lat[t]['rate_hz'] for t in shown if t in lat}
        rows.append((f'bridge, one client on every topic ({len(lat)} topics, '
                     f'{total / 1e6:.1f} MB/s to it)', busy, lat, rates, rtf))
        rows.append(('DDS alone: an rclpy subscriber (raw) in another process, same probes',
                     None, dds_lat, None, None))
        if report.get('errors'):
            notes.append(f'client: {report["errors"]}')

        # 3. the recorder on the same topics
        rec = Script(['record_demo.sh', str(tmp / 'bag'), '--all'], env, tmp / 'record.log')
        scripts.append(rec)
        listener.wait_for(lambda: all(f'recording {t} ' in rec.output() for t in want), 60.0,
                          'the recorder to subscribe\n' + rec.output()[-2000:])
        rec_cpu, rtf = sim_rtf(ns.seconds, lambda: cpu_percent(rec.proc.pid, ns.seconds))
        rec.stop(signal.SIGINT)
        rows.append(('peer: record_demo.sh --all on the same topics (no client)', rec_cpu, None,
                     None, rtf))
    finally:
        if probes is not None:
            probes.stop()
        listener.close()
        for s in reversed(scripts):
            s.stop(signal.SIGTERM)
        shutil.rmtree(tmp, ignore_errors=True)

    def fmt_lat(lat, topic):
        t = (lat or {}).get(topic)
        if not t or t.get('p50_ms') is None:
            return '-'
        return (f'{t["p50_ms"]:.1f} / {t["p90_ms"]:.1f} / {t["p99_ms"]:.1f} '
                f'(n={t["samples"]})')

    print(f'\nbench_foxglove: {platform.node()}, {os.cpu_count()} cores, '
          f'{platform.processor() or platform.machine()}, {ns.seconds:.0f} s windows\n')
    print('| what | CPU [% of a core] | latency small probe p50/p90/p99 [ms] | '
          'latency image probe p50/p90/p99 [ms] | sim RTF |')
    print('|---|---|---|---|---|')
    for what, cpu, lat, rates, rtf in rows:
        print(f'| {what} | {"-" if cpu is None else f"{cpu:.0f}"} | '
              f'{fmt_lat(lat, "/bench/probe/small")} | {fmt_lat(lat, "/bench/probe/image")} | '
              f'{"-" if rtf is None else f"{rtf:.2f}"} |')
        if rates:
            print('|  rates at the client [Hz of wall time] | '
                  + ', '.join(f'{t} {r:.1f}' for t, r in rates.items()) + ' | | | |')
    for note in notes:
        print(f'note: {note}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
