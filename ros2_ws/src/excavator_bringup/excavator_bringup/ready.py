"""Wait until the graph is ready: topics carry messages, services answer to discovery.

    wait_ready [--topic NAME ...] [--service NAME ...] [--timeout S]

Readiness is checked on the wire, not by a fixed sleep: a topic is ready when a message has
arrived (any QoS-compatible subscription), a service when a client sees its server. Exit status
0 when all are ready, 1 (naming what is missing) after the timeout [s of wall time].
"""
import argparse
import importlib
import sys
import time

from excavator_common.spin import background_node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy


def interface_class(type_name: str):
    """'pkg/msg/Type' or 'pkg/srv/Type' -> the Python class (rosidl_runtime_py is absent)."""
    pkg, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


def wait_ready(node, topics, services, timeout: float) -> list:
    """Return the names that are still not ready after timeout [s]."""
    seen = set()
    subs = []
    deadline = time.monotonic() + timeout
    pending_topics = list(topics)
    while pending_topics and time.monotonic() < deadline:
        types = dict(node.get_topic_names_and_types())
        for name in list(pending_topics):
            if name in types:
                msg_type = interface_class(types[name][0])
                # Best effort + volatile matches every publisher's QoS.
                qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
                                 durability=DurabilityPolicy.VOLATILE)
                subs.append(node.create_subscription(
                    msg_type, name, lambda _m, n=name: seen.add(n), qos))
                pending_topics.remove(name)
        time.sleep(0.1)
    missing = list(pending_topics)
    for name in services:
        types = None
        while time.monotonic() < deadline:
            found = dict(node.get_service_names_and_types())
            if name in found:
                types = found[name][0]
                break
            time.sleep(0.1)
        if types is None:
            missing.append(name)
            continue
        client = node.create_client(interface_class(types), name)
        if not client.wait_for_service(timeout_sec=max(0.0, deadline - time.monotonic())):
            missing.append(name)
    while time.monotonic() < deadline and not all(t in seen for t in topics if t not in missing):
        time.sleep(0.05)
    missing += [t for t in topics if t not in seen and t not in missing]
    return missing


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--topic', action='append', default=[], help='a topic that must carry data')
    ap.add_argument('--service', action='append', default=[], help='a service that must exist')
    ap.add_argument('--timeout', type=float, default=120.0, help='[s] wall time')
    ns = ap.parse_args(argv)
    with background_node('wait_ready') as node:
        missing = wait_ready(node, ns.topic, ns.service, ns.timeout)
    if missing:
        print(f'not ready after {ns.timeout:.0f} s: {", ".join(missing)}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
