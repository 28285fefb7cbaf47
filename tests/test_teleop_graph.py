"""Keyboard teleoperation as a person uses it: scripts/teleop.sh in a terminal (a pty here).

The simulator and control start from their scripts; scripts/teleop.sh runs in a pseudo-terminal
whose keys this test types, at a terminal's auto-repeat rate while a key is held. The joints are
measured from /joint_states over DDS. Teleop goes through control: the only publisher of
/effort_controller/commands is the joint controller.
"""
import math
import os
import pty
import signal
import subprocess
import threading
import time
from typing import Callable

from excavator_common.timeutil import stamp_s
from excavator_description.kinematics import ExcavatorKinematics
from excavator_interfaces.msg import ControlStatus, TaskTrajectory
from graph import fresh_domain, Listener, ROOT, ros_env, Script
import numpy as np
from plans import cylindrical_plan, plan_msg
import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                      history=HistoryPolicy.KEEP_LAST)
LATCHED = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
KIN = ExcavatorKinematics()
REPEAT = 0.04  # [s] auto-repeat period of a held key (25 Hz, a common terminal setting)


def swing_plan(start, dphi: float, duration: float, stamp: float) -> TaskTrajectory:
    """A minimum-jerk swing by dphi [rad] about the swing axis from the pose start."""
    t = np.linspace(0.0, duration, int(duration * 50) + 1)
    phi = math.atan2(start[1], start[0])
    pos, vel, acc = cylindrical_plan(t, start, phi_moves=[(0.0, duration, phi + dphi)])
    return plan_msg(t, pos, vel, acc, stamp)


class Terminal:
    """scripts/teleop.sh on a pty: type keys, read the screen."""

    def __init__(self, args, env):
        master, slave = pty.openpty()
        env = dict(env, TERM='xterm', COLUMNS='200', LINES='40')
        self.proc = subprocess.Popen([str(ROOT / 'scripts' / 'teleop.sh'), *args], env=env,
                                     stdin=slave, stdout=slave, stderr=slave,
                                     start_new_session=True)
        os.close(slave)
        self.master = master
        self.lock = threading.Lock()
        self.screen = b''
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        while True:
            try:
                data = os.read(self.master, 4096)
            except OSError:
                return
            if not data:
                return
            with self.lock:
                self.screen = (self.screen + data)[-200000:]

    def text(self) -> str:
        with self.lock:
            return self.screen.decode('utf-8', errors='replace')

    def last_line(self) -> str:
        return self.text().split('\r')[-1]

    def type(self, keys: str) -> None:
        os.write(self.master, keys.encode())

    def hold(self, key: str, until: Callable[[], bool], what: str,
             timeout: float = 60.0) -> None:
        """Hold a key until `until()`: the terminal repeats it every REPEAT s of wall time (a
        terminal's auto-repeat runs on the wall clock); how long is decided by what the test
        observes, never by the wall clock."""
        deadline = time.monotonic() + timeout
        while not until():
            if time.monotonic() > deadline:
                raise AssertionError(f'held {key!r} for {timeout:.0f} s without {what}')
            self.type(key)
            time.sleep(REPEAT)

    def wait_for(self, words: str, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if words in self.last_line():
                return
            time.sleep(0.05)
        raise AssertionError(f'the teleop screen did not show {words!r} within {timeout:.0f} '
                             f's; its last line: {self.last_line()!r}')

    def stop(self, timeout: float = 10.0) -> int:
        if self.proc.poll() is None:
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        try:
            os.close(self.master)
        except OSError:
            pass
        return self.proc.returncode


class Graph:
    def __init__(self, tmp, domain: int):
        self.env = env = ros_env(domain)
        self.sim = Script(['start_sim.sh', '--no-stereo', '--no-lasers'], env,
                          tmp / 'start_sim.log')
        self.control = Script(['start_control.sh'], env, tmp / 'start_control.log')
        self.term = None
        self.listener = Listener('teleop_test', domain)
        lst = self.listener
        lst.record(Clock, '/clock', RELIABLE, keep=50)
        lst.record(JointState, '/joint_states', RELIABLE, keep=6000)
        lst.record(ControlStatus, '/control/status', LATCHED, keep=2000)
        self.lock = threading.Lock()
        self.commands = []  # sim time at receipt [s]
        lst.node.create_subscription(Float64MultiArray, '/effort_controller/commands',
                                     self._on_command, RELIABLE)
        self.plan_pub = lst.node.create_publisher(TaskTrajectory, '/control/task_trajectory',
                                                  RELIABLE)

    def _on_command(self, msg) -> None:
        with self.lock:
            self.commands.append(self.now())

    def now(self) -> float:
        return self.listener.sim_now()

    def joints(self, t0: float, t1: float = math.inf):
        return self.listener.joints(t0, t1)

    def q(self) -> np.ndarray:
        return np.array(self.listener.get('/joint_states')[-1].position)

    def wait_sim(self, dt: float) -> None:
        self.listener.wait_sim(self.now() + dt, f'{dt:g} s of sim time')

    def hold(self, key: str, sim_seconds: float) -> None:
        """Hold a key on the terminal for `sim_seconds` of sim time."""
        target = self.now() + sim_seconds
        self.term.hold(key, lambda: self.now() >= target, f'{sim_seconds:g} s of sim time',
                       timeout=10.0 * sim_seconds + 30.0)

    def states(self, since: float):
        return [m for m in self.listener.get('/control/status')
                if stamp_s(m.header.stamp) >= since]

    def wait_state(self, state: str, since: float, timeout: float = 20.0) -> ControlStatus:
        def found():
            return [m for m in self.states(since) if m.state == state]
        self.listener.wait_for(lambda: bool(found()), timeout, f'control/status {state!r}'
                               + self.logs())
        return found()[0]

    def logs(self) -> str:
        return ''.join(f'\n--- {s.log_path.name} ---\n' + s.output()[-2000:]
                       for s in (self.sim, self.control))


@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    g = Graph(tmp_path_factory.mktemp('teleop'), fresh_domain())
    term = None
    try:
        g.listener.wait_for(lambda: g.listener.get('/joint_states'), 90.0,
                            'the first joint state' + g.logs())
        g.wait_state('holding', -1.0, 60.0)
        term = Terminal(['--scale', '0.5'], g.env)
        term.wait_for('control: holding', 60.0)
        term.wait_for('pivot', 30.0)
        g.term = term
        yield g
    finally:
        if term is not None and term.proc.poll() is None:
            term.type('q')
            term.stop()
        g.listener.close()
        rcs = [g.control.stop(signal.SIGTERM), g.sim.stop(signal.SIGTERM)]
        assert all(rc in (0, 143) for rc in rcs), f'scripts ended {rcs}' + g.logs()


def test_the_screen_shows_the_keys_and_the_machine(graph):
    text = graph.term.text()
    for words in ('swing left', 'EMERGENCY STOP', 'task: z'):
        assert words in text, f'the help lacks {words!r}'
    line = graph.term.last_line()
    q = graph.q()
    assert 'joint  50 %' in line and 'pivot' in line and 'rad' in line, line
    # The joints on screen are the measured ones (3 decimals).
    assert f'{q[1]:+.3f}'[:-1] in line, (line, q)


def test_joint_keys_swing_and_the_deadman_holds(graph):
    # Right, away from the truck (at the simulator's default pose, on the left): swinging left
    # with the bucket this low would hit it at about 0.67 rad.
    t0 = graph.now()
    q0 = graph.q()
    graph.hold('d', 1.5)                           # swing right, 0.5 x 1.0 rad/s
    graph.wait_state('teleop', t0)
    held = graph.wait_state('holding', t0 + 1.0)   # let go: the deadman, then at rest
    graph.wait_sim(0.5)
    q1 = graph.q()
    print(f'\nswing key for 1.5 s: swing {q0[0]:.3f} -> {q1[0]:.3f} rad, others moved '
          f'{np.abs(q1[1:] - q0[1:]).max():.4f} rad; control: {held.message}')
    assert q1[0] - q0[0] < -0.15
    assert np.abs(q1[1:] - q0[1:]).max() < 0.01
    assert 'teleop ended' in held.message and 'stuck' not in held.message
    _, q, qd = graph.joints(graph.now() - 0.4)
    assert np.abs(qd).max() < 0.02 and np.abs(q - q[-1]).max() < 2e-3


def test_task_keys_lift_the_pivot_straight_up(graph):
    graph.term.type('m')
    graph.term.wait_for('task ', 5.0)
    t0 = graph.now()
    p0 = KIN.fk(graph.q())
    graph.hold('w', 2.0)                           # z up, 0.5 x 1.0 m/s
    graph.wait_sim(1.5)
    p1 = KIN.fk(graph.q())
    print(f'\nz key for 2 s: pivot {np.round(p0[:3], 3)} -> {np.round(p1[:3], 3)} m, q '
          f'{p0[3]:.3f} -> {p1[3]:.3f} rad')
    assert p1[2] - p0[2] > 0.3
    assert np.linalg.norm(p1[:2] - p0[:2]) < 0.03
    assert abs(p1[3] - p0[3]) < 0.01
    assert any(m.state == 'teleop' for m in graph.states(t0))


def test_the_emergency_stop_key_holds_the_arm_against_more_keys(graph):
    graph.term.type('m')                           # joint mode
    graph.term.wait_for('joint ', 5.0)
    t0 = graph.now()
    graph.hold('a', 1.5)                           # swing left (back towards 0)
    _, _, qd = graph.joints(graph.now() - 0.3)
    assert np.abs(qd[:, 0]).max() > 0.05, 'the arm was not moving when the stop was pressed'
    graph.term.type('e')
    engaged = stamp_s(graph.wait_state('estop', t0, 10.0).header.stamp)
    graph.hold('a', 2.5)                           # the person keeps pressing: nothing moves
    graph.wait_sim(0.5)
    _, q, _ = graph.joints(engaged + 0.8)
    late = [t for t in graph.commands if t > engaged + 0.7]
    pivots = KIN.fk_batch(q)[:, :3]
    drift = float(np.linalg.norm(pivots - pivots[0], axis=1).max())
    print(f'\nemergency stop key: {len(q)} joint states after it, pivot drift '
          f'{drift * 1000:.1f} mm, {len(late)} effort commands after 0.7 s')
    assert len(q) > 100
    assert drift < 0.005
    assert not late, 'control still commands after the emergency stop'
    assert 'engaged' in graph.term.last_line()
    # Release: control holds again; the keys drive again.
    graph.term.type('r')
    graph.wait_state('holding', engaged + 0.5, 10.0)
    q0 = graph.q()
    graph.hold('a', 1.0)
    graph.wait_sim(0.5)
    assert graph.q()[0] - q0[0] > 0.05


def test_plans_are_refused_while_the_operator_drives_and_the_operator_overrides_a_plan(graph):
    # While a key is held (until the refusal is seen), a plan from the current pose is refused.
    refusal = threading.Event()
    held = threading.Thread(target=graph.term.hold, args=('d', refusal.is_set, 'the refusal'))
    held.start()
    try:
        graph.wait_sim(0.6)
        t0 = graph.now()
        graph.plan_pub.publish(swing_plan(KIN.fk(graph.q()), -0.3, 6.0, round(t0 + 0.3, 3)))
        refused = graph.wait_state('rejected', t0, 20.0)
        assert 'operator is driving' in refused.message, refused.message
    finally:
        refusal.set()
        held.join()
    graph.wait_state('holding', graph.now(), 30.0)
    graph.wait_sim(0.5)
    # At rest, a plan is taken; a key then takes the arm over and aborts the plan.
    t1 = graph.now()
    stamp = round(t1 + 0.3, 3)
    graph.plan_pub.publish(swing_plan(KIN.fk(graph.q()), -0.3, 6.0, stamp))
    graph.wait_state('executing', t1, 20.0)
    graph.wait_sim(1.5)
    t2 = graph.now()
    graph.term.hold('w', lambda: any(m.state == 'teleop' for m in graph.states(t2)),
                    'control taking the keys')     # boom up, until control takes it over
    took = graph.wait_state('teleop', t2, 10.0)
    print(f'\noverride: {took.message}')
    assert 'aborting the trajectory' in took.message
    graph.wait_state('holding', t2, 30.0)
    # Nothing of the plan after control said it took over (before that, its 10 Hz 'executing'
    # may be stamped after t2: this process's /clock is behind control's).
    took_at = stamp_s(took.header.stamp)
    late = [m for m in graph.states(took_at) if m.state in ('executing', 'done')
            and stamp_s(m.header.stamp) > took_at
            and abs(stamp_s(m.trajectory_stamp) - stamp) < 1e-6]
    assert not late, 'the aborted plan went on'


def test_teleop_never_commands_efforts_itself_and_quits_cleanly(graph):
    infos = graph.listener.node.get_publishers_info_by_topic('/effort_controller/commands')
    assert [i.node_name for i in infos] == ['joint_controller']
    graph.term.type('q')
    assert graph.term.stop() == 0
