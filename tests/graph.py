"""Helpers for integration tests: start the project's scripts, listen on the wire.

Tests start the real processes through the same scripts a user runs, each test module on a
ROS_DOMAIN_ID of its own, and listen from this pytest process over DDS.
"""
import os
from pathlib import Path
import signal
import subprocess
import threading
import time
from typing import Callable, Dict, List, Optional

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

ROOT = Path(__file__).resolve().parent.parent


def fresh_domain() -> int:
    """A ROS domain id of this test run's own (pid-based, within 1..101)."""
    return 1 + (os.getpid() * 7 + int(time.time() * 1000)) % 101


class Script:
    """A project script run in the background, in a process group of its own."""

    def __init__(self, args: List[str], env: Dict[str, str], log: Path):
        self.log_path = log
        self._log = open(log, 'w')
        self.proc = subprocess.Popen([str(ROOT / 'scripts' / args[0])] + args[1:], env=env,
                                     stdout=self._log, stderr=subprocess.STDOUT,
                                     start_new_session=True)

    def output(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text()

    def stop(self, sig: int = signal.SIGTERM, timeout: float = 20.0) -> int:
        """Stop the script like a user would; return its exit status."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        self._log.close()
        return self.proc.returncode

    def leftovers(self) -> List[str]:
        """Processes still alive in the script's process group or below it."""
        out = subprocess.run(['ps', '-eo', 'pid,pgid,args'], capture_output=True, text=True)
        left = []
        for line in out.stdout.splitlines()[1:]:
            parts = line.split(None, 2)
            if len(parts) == 3 and str(ROOT) in parts[2] and 'pytest' not in parts[2] \
                    and os.environ.get('ROS_DOMAIN_ID', '') and parts[0] != str(os.getpid()):
                left.append(line.strip())
        return left


def ros_env(domain: int) -> Dict[str, str]:
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    return env


class Listener:
    """An rclpy node on a domain and context of its own, spinning in a background thread.

    Each Listener has its own rclpy Context, so that test modules in one pytest process, each
    on its own ROS_DOMAIN_ID, do not hear each other's graphs.
    """

    def __init__(self, name: str = 'test_listener', domain: Optional[int] = None):
        if domain is None:
            domain = int(os.environ.get('ROS_DOMAIN_ID', '0'))
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = Node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()
        self.lock = threading.Lock()
        self.messages: Dict[str, list] = {}

    def record(self, msg_type, topic: str, qos, keep: Optional[int] = None) -> None:
        """Keep every message of a topic (or the last `keep`)."""
        def callback(msg) -> None:
            with self.lock:
                box = self.messages.setdefault(topic, [])
                box.append(msg)
                if keep and len(box) > keep:
                    del box[0]
        self.messages.setdefault(topic, [])
        self.node.create_subscription(msg_type, topic, callback, qos)

    def get(self, topic: str) -> list:
        with self.lock:
            return list(self.messages.get(topic, []))

    def clear(self, topic: Optional[str] = None) -> None:
        with self.lock:
            for key in ([topic] if topic else list(self.messages)):
                self.messages[key] = []

    def wait_for(self, predicate: Callable[[], bool], timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return
            time.sleep(0.05)
        raise AssertionError(f'timed out after {timeout:.0f} s waiting for {what}')

    def call(self, srv_type, name: str, request, timeout: float = 10.0):
        client = self.node.create_client(srv_type, name)
        if not client.wait_for_service(timeout_sec=timeout):
            raise AssertionError(f'service {name} is not available after {timeout:.0f} s')
        result = client.call(request, timeout_sec=timeout)
        self.node.destroy_client(client)
        if result is None:
            raise AssertionError(f'service {name} did not answer within {timeout:.0f} s')
        return result

    def close(self) -> None:
        self.executor.shutdown()
        self.thread.join(timeout=2.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def stamp_s(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9
