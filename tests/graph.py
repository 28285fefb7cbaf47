"""Helpers for integration tests: start the project's scripts, listen on the wire.

Tests start the real processes through the same scripts a user runs, each test module on a
ROS domain of its own, and listen from this pytest process over DDS. The domain is passed
explicitly: to the scripts in their environment (ros_env), to this process's nodes in their
rclpy Context (Listener); this process's own os.environ is never changed.
"""
import fcntl
import math
import os
from pathlib import Path
import signal
import subprocess
import tempfile
import threading
import time
from typing import Callable, Dict, List, Optional, Sequence, Tuple
import uuid

from excavator_common.spin import SpinThread
from excavator_common.timeutil import stamp_s
import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

ROOT = Path(__file__).resolve().parent.parent
DOMAINS = range(1, 102)  # Linux: ids above 101 reach into the ephemeral ports (Fast DDS)
# Never handed out: scripts/env.sh's default, which a user's shell and its nodes are on.
AMBIENT = {42, int(os.environ.get('ROS_DOMAIN_ID', '42') or 42)}
RUN_MARK = 'EXCAVATOR_TEST_RUN'  # in the environment of what a test starts (ros_env)
_LOCKS = Path(tempfile.gettempdir()) / 'excavator_test_domains'
_held: Dict[int, object] = {}


def fresh_domain() -> int:
    """A ROS domain id that no other test process on this machine holds, for this process.

    Each id is reserved with an exclusive lock on a file in /tmp that is held until this
    process ends, so that test runs side by side (and the modules of one run) never share a
    graph. Starts from a pid-based id so that a free one is usually found at once.
    """
    _LOCKS.mkdir(exist_ok=True)
    first = (os.getpid() * 7) % len(DOMAINS)
    for k in range(len(DOMAINS)):
        domain = DOMAINS[(first + k) % len(DOMAINS)]
        if domain in _held or domain in AMBIENT:
            continue
        f = open(_LOCKS / f'{domain}.lock', 'w')
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        _held[domain] = f
        return domain
    raise RuntimeError(f'every ROS domain in {DOMAINS} is held by a test process')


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


def processes_of(env: Dict[str, str]) -> List[int]:
    """The pids of the processes started with `env` (from ros_env) and their descendants: they
    carry its RUN_MARK value in their environment, which no other process has."""
    mine = f'{RUN_MARK}={env[RUN_MARK]}'.encode()
    pids = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            environ = (entry / 'environ').read_bytes().split(b'\0')
        except OSError:
            continue
        if mine in environ:
            pids.append(int(entry.name))
    return pids


def ros_env(domain: int) -> Dict[str, str]:
    """The environment for the scripts a test starts on `domain`, marked (RUN_MARK) so that
    processes_of finds exactly them and what they start."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env[RUN_MARK] = f'{os.getpid()}-{domain}-{uuid.uuid4().hex}'
    # The domain's lock file is held by this process (fresh_domain): the scripts must not take
    # it again (scripts/lib/domain.sh).
    env['EXCAVATOR_DOMAIN_HELD'] = str(domain)
    return env


class Listener:
    """An rclpy node on a domain and context of its own, spinning in a background thread.

    Each Listener has its own rclpy Context on the domain it is given, so that test modules in
    one pytest process, each on its own domain, do not hear each other's graphs.
    """

    def __init__(self, name: str, domain: int):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = Node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.spinner = SpinThread(self.executor, f'{name}_spin')
        self.lock = threading.Lock()
        self.messages: Dict[str, list] = {}

    def record(self, msg_type, topic: str, qos, keep: Optional[int] = None,
               raw: bool = False, time_base: bool = False) -> None:
        """Keep every message of a topic (or the last `keep`); `raw`: the serialized bytes.

        `time_base`: keep only the newest time base. A sim reset starts sim time again at 0,
        and a message stamped before it can still arrive after a test cleared the topic; when
        a message is stamped more than 0.5 s earlier than the one before it (header.stamp, or
        a Clock's clock), what was kept is dropped. (Two publishers' stamps can cross by a
        little; a reset goes back by the seconds the run had.)
        """
        last = [None]

        def callback(msg) -> None:
            with self.lock:
                box = self.messages.setdefault(topic, [])
                if time_base:
                    t = stamp_s(msg.clock if hasattr(msg, 'clock') else msg.header.stamp)
                    if last[0] is not None and t < last[0] - 0.5:
                        box.clear()
                    last[0] = t
                box.append(bytes(msg) if raw else msg)
                if keep and len(box) > keep:
                    del box[0]
        self.messages.setdefault(topic, [])
        # (Never destroyed while the executor spins: rclpy's executor thread can die of it.)
        self.node.create_subscription(msg_type, topic, callback, qos, raw=raw)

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

    def sim_now(self) -> float:
        """Sim time [s]: the newest /clock recorded (record(Clock, '/clock', ...)); 0 before."""
        clocks = self.get('/clock')
        return stamp_s(clocks[-1].clock) if clocks else 0.0

    def wait_sim(self, sim_t: float, what: str) -> None:
        """Wait until sim time reaches `sim_t` [s]. The wall-time bound only ends a hung test:
        twenty times the sim time still to go, and 60 s more."""
        span = max(sim_t - self.sim_now(), 0.0)
        self.wait_for(lambda: self.sim_now() >= sim_t, 20.0 * span + 60.0,
                      f'sim time {sim_t:.2f} s ({what})')

    def joints(self, t0: float, t1: float = math.inf):
        """(stamps [s], positions, velocities) of the recorded /joint_states with stamps in
        [t0, t1], as arrays (N,), (N, 4), (N, 4)."""
        msgs = [m for m in self.get('/joint_states') if t0 <= stamp_s(m.header.stamp) <= t1]
        return (np.array([stamp_s(m.header.stamp) for m in msgs]),
                np.array([m.position for m in msgs]).reshape(-1, 4),
                np.array([m.velocity for m in msgs]).reshape(-1, 4))

    def call(self, srv_type, name: str, request, timeout: float = 30.0):
        client = self.node.create_client(srv_type, name)
        if not client.wait_for_service(timeout_sec=timeout):
            raise AssertionError(f'service {name} is not available after {timeout:.0f} s')
        result = client.call(request, timeout_sec=timeout)
        self.node.destroy_client(client)
        if result is None:
            raise AssertionError(f'service {name} did not answer within {timeout:.0f} s')
        return result

    def close(self) -> None:
        self.spinner.stop()
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


# --- /diagnostics ---------------------------------------------------------------------------
DIAGNOSTICS_QOS = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)


def _level(status) -> int:
    """A DiagnosticStatus level as an int (rclpy gives bytes, rosbags an int)."""
    return status.level if isinstance(status.level, int) else status.level[0]


def node_diagnostics(arrays, node: str, monitors) -> List[Dict[str, tuple]]:
    """The arrays that `node` published (DiagnosticArray, rclpy's or rosbags'), in order,
    each as {monitor: (level, message, values)}, after checking the layout that
    excavator_common.diagnostics promises: a first status named after the node, with the worst
    level of the others (STALE only when all are); then '<node>: <monitor>' for each of
    `monitors` (and maybe more); every level OK 0, WARN 1, ERROR 2 or STALE 3; the node as
    hardware_id."""
    out = []
    for array in arrays:
        mine = [s for s in array.status if s.hardware_id == node]
        if not mine:
            continue
        head, rest = mine[0], mine[1:]
        assert head.name == node, f'{node}: the first status is {head.name!r}'
        levels = [_level(s) for s in rest]
        assert all(lv in (0, 1, 2, 3) for lv in levels + [_level(head)]), (node, levels)
        real = [lv for lv in levels if lv != 3]
        assert _level(head) == (max(real) if real else 3 if levels else 0), (node, head, levels)
        by_name = {}
        for s in rest:
            assert s.name.startswith(f'{node}: '), (node, s.name)
            by_name[s.name[len(node) + 2:]] = (_level(s), s.message,
                                               {kv.key: kv.value for kv in s.values})
        missing = set(monitors) - set(by_name)
        assert not missing, f'{node} does not report {sorted(missing)}: {sorted(by_name)}'
        out.append(by_name)
    return out


FEEDBACK_TOPIC = '/excavator/load_truck/_action/feedback'
_DEEP = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


class LoadGraph:
    """The load's graph as a user starts it, for tests of /excavator/load_truck: the simulator
    (lasers, no stereo; `sim_args` added to start_sim.sh's), perception (lasers), the planner
    (a library in `tmp`), control and the task node, each from its own script, on `domain`;
    a Listener named `name` that records the action's feedback as the server published it
    (rclpy's client drops what comes after the result), and the action's client."""

    def __init__(self, tmp: Path, domain: int, name: str, sim_args: Sequence[str] = ()):
        from excavator_interfaces.action import LoadTruck
        from rclpy.action import ActionClient
        self.tmp, self.env = tmp, ros_env(domain)
        self.scripts = [
            Script(['start_sim.sh', '--no-stereo', *sim_args], self.env, tmp / 'sim.log'),
            Script(['start_perception.sh', '--no-stereo'], self.env, tmp / 'perception.log'),
            Script(['start_planner.sh', '--library', str(tmp / 'library')], self.env,
                   tmp / 'planner.log'),
            Script(['start_control.sh'], self.env, tmp / 'control.log'),
            Script(['start_task.sh'], self.env, tmp / 'task.log')]
        self.listener = Listener(name, domain)
        self.listener.record(LoadTruck.Impl.FeedbackMessage, FEEDBACK_TOPIC, _DEEP, keep=3000)
        self.action = ActionClient(self.listener.node, LoadTruck, '/excavator/load_truck')

    def logs(self) -> str:
        return ''.join(f'\n--- {s.log_path.name} ---\n' + s.output()[-2500:]
                       for s in self.scripts)

    def wait_for(self, predicate, timeout: float, what: str) -> None:
        try:
            self.listener.wait_for(predicate, timeout, what)
        except AssertionError as exc:
            raise AssertionError(f'{exc}{self.logs()}') from None

    def ready(self, primitives: Sequence[Tuple[str, str]]) -> None:
        """Wait for the action's server, learn the (name, bag in bags/) primitives through
        /dmp_planner/learn_from_bag, and wait for control to hold (it records
        /control/status)."""
        from excavator_interfaces.msg import ControlStatus
        from excavator_interfaces.srv import LearnFromBag
        assert self.action.wait_for_server(timeout_sec=120.0), 'no /excavator/load_truck' + \
            self.logs()
        for name, bag in primitives:
            req = LearnFromBag.Request(bag_path=str(ROOT / 'bags' / bag), name=name, topic='')
            res = self.listener.call(LearnFromBag, '/dmp_planner/learn_from_bag', req, 120.0)
            assert res.success, res.message
        self.wait_for(lambda: any(m.code == ControlStatus.HOLDING
                                  for m in self.listener.get('/control/status')), 120.0,
                      'control holding')

    def send(self, goal):
        """Send a goal; returns its handle (accepted), the future of its result, and a function
        that gives the feedback published for it so far. The requests go from the listener's
        executor thread (in_executor): from this thread rclpy's client may drop the answer."""
        from excavator_common.spin import in_executor
        from unique_identifier_msgs.msg import UUID
        goal_id = UUID(uuid=list(uuid.uuid4().bytes))
        node = self.listener.node
        future = in_executor(node, self.action.send_goal_async, goal, goal_uuid=goal_id)
        self.wait_for(future.done, 120.0, 'the goal to be answered')
        handle = future.result()
        assert handle.accepted, 'the goal was not accepted'
        key = bytes(goal_id.uuid)

        def feedback() -> list:
            return [m.feedback for m in self.listener.get(FEEDBACK_TOPIC)
                    if bytes(m.goal_id.uuid) == key]
        return handle, in_executor(node, handle.get_result_async), feedback

    def result(self, future, sim_bound: float, what: str):
        """Wait for a result within sim_bound [s] of sim time (and ten times that of wall)."""
        end = self.listener.sim_now() + sim_bound
        self.wait_for(lambda: future.done() or self.listener.sim_now() > end,
                      10.0 * sim_bound + 60.0, what)
        assert future.done(), f'no result within {sim_bound:.0f} s of sim time ({what})' + \
            self.logs()
        return future.result()

    def close(self) -> None:
        self.listener.close()
        for s in reversed(self.scripts):
            s.stop()
