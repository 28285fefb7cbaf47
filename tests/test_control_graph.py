"""Control against the real simulator: scripts/start_sim.sh and scripts/start_control.sh.

Separate processes, real DDS; this pytest process sends plans, calls the emergency stop and
listens. Errors are measured from /joint_states (FK of the kinematics core) against the test's
own reference at the same sim time.

The simulator runs at real-time factor 1, not --fast: control is a sampled feedback loop whose
latency (DDS, Python) is fixed in wall time, so in sim time it would grow with the speed-up, and
the machine it stands for runs in real time. At factor 1 the physics also needs less CPU than
--fast (it sleeps). Stereo and lasers are off: control uses neither.

Order matters (one simulator for the module): holding and the refused plans with the full
bucket, then the swing-and-dump (which empties it), the emergency stop, and last the watchdog,
which runs a control process of its own on relayed joint states.
"""
import math
import re
import signal
import subprocess
import threading

from diagnostic_msgs.msg import DiagnosticArray
from excavator_common.timeutil import stamp_s
from excavator_description.kinematics import ExcavatorKinematics
from excavator_interfaces.msg import ControlStatus, PayloadStatus, TaskTrajectory
from graph import DIAGNOSTICS_QOS, fresh_domain, Listener, node_diagnostics, ROOT, ros_env
from graph import Script
import numpy as np
from plans import cylindrical_plan, plan_msg
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool

RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                      history=HistoryPolicy.KEEP_LAST)
LATCHED = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
SIM_ARGS = ['start_sim.sh', '--no-stereo', '--no-lasers']
RELAYED = '/relay/joint_states'
KIN = ExcavatorKinematics()
ESTOP_CLI = ROOT / 'ros2_ws/install/excavator_control/lib/excavator_control/estop'


# Swing and dump: lift to dump height and pull in while q stays near pi (the load stays in),
# swing 90 deg to the left over the truck (default pose: x 1 m, y 6 m), then lower q to dump.
SWING_DUMP_S = 8.5
DUMP_START_S = 5.0


def swing_dump(start, t):
    return cylindrical_plan(t, start, r_moves=[(0.0, 2.5, 5.5)], z_moves=[(0.0, 2.5, 4.5)],
                            phi_moves=[(1.0, 4.5, math.pi / 2)],
                            q_moves=[(0.0, 2.5, 3.0), (DUMP_START_S, 3.5, 0.6)])


# --- the graph -----------------------------------------------------------------------------------
class Graph:
    """The simulator, control, and this process's listener with a few recorders of its own."""

    def __init__(self, tmp, domain: int):
        self.tmp, self.env = tmp, ros_env(domain)
        self.sim = Script(SIM_ARGS, self.env, tmp / 'start_sim.log')
        self.controls = []
        self.listener = Listener('control_test', domain)
        lst = self.listener
        lst.record(Clock, '/clock', RELIABLE, keep=200)
        lst.record(JointState, '/joint_states', RELIABLE, keep=4000)
        lst.record(ControlStatus, '/control/status', LATCHED, keep=2000)
        lst.record(PayloadStatus, '/sim/payload', RELIABLE, keep=400)
        lst.record(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS, keep=300)
        self.lock = threading.Lock()
        self.commands = []  # (sim time at receipt [s], efforts)
        lst.node.create_subscription(Float64MultiArray, '/effort_controller/commands',
                                     self._on_command, RELIABLE)
        self.plan_pub = lst.node.create_publisher(TaskTrajectory, '/control/task_trajectory',
                                                  RELIABLE)
        self.relay_on = False
        self.relay_pub = lst.node.create_publisher(JointState, RELAYED, RELIABLE)
        lst.node.create_subscription(JointState, '/joint_states', self._relay, RELIABLE)

    def _on_command(self, msg) -> None:
        with self.lock:
            self.commands.append((self.now(), list(msg.data)))
            if len(self.commands) > 6000:
                del self.commands[:1000]

    def _relay(self, msg) -> None:
        if self.relay_on:
            self.relay_pub.publish(msg)

    def start_control(self, *args: str) -> Script:
        log = self.tmp / f'start_control_{len(self.controls)}.log'
        script = Script(['start_control.sh', *args], self.env, log)
        self.controls.append(script)
        return script

    def now(self) -> float:
        return self.listener.sim_now()

    def wait_until(self, sim_t: float, what: str) -> None:
        """Until sim time is at sim_t and the joint states up to it are here too (/clock and
        /joint_states reach this process separately)."""
        self.listener.wait_sim(sim_t, what)
        self.listener.wait_for(lambda: self.joints(sim_t - 0.011)[0].size > 0, 30.0,
                               f'the joint states up to {sim_t:.2f} s ({what})')

    def joints(self, t0: float, t1: float = math.inf):
        return self.listener.joints(t0, t1)

    def latest_q(self) -> np.ndarray:
        return np.array(self.listener.get('/joint_states')[-1].position)

    def command_times(self, t0: float, t1: float = math.inf) -> np.ndarray:
        with self.lock:
            return np.array([c[0] for c in self.commands if t0 <= c[0] <= t1])

    def statuses(self, since: float = -1.0, stamp: float = None):
        out = []
        for m in self.listener.get('/control/status'):
            if stamp_s(m.header.stamp) < since:
                continue
            if stamp is not None and abs(stamp_s(m.trajectory_stamp) - stamp) > 1e-6:
                continue
            out.append(m)
        return out

    def wait_status(self, state: str, timeout: float, since: float = -1.0,
                    stamp: float = None, words: str = '') -> ControlStatus:
        def found():
            return [m for m in self.statuses(since, stamp) if m.state == state
                    and words in m.message]
        try:
            self.listener.wait_for(lambda: bool(found()), timeout,
                                   f'control/status {state!r} {words!r}')
        except AssertionError as exc:
            last = [(m.state, m.message) for m in self.statuses()[-2:]]
            raise AssertionError(f'{exc} (the last two: {last})' + self.logs()) from None
        return found()[0]

    def send(self, t, pos, vel, acc, lead: float = 0.5) -> float:
        start = round(self.now() + lead, 3)
        self.plan_pub.publish(plan_msg(t, pos, vel, acc, start))
        return start

    def started(self, stamp: float, timeout: float = 20.0) -> float:
        """The sim time at which control started the plan of `stamp`, as its 'executing' status
        says: the stamp, or later when the plan reached control after it (it then starts at
        once); how long the plan took to arrive is the wall clock's, and is not assumed."""
        status = self.wait_status('executing', timeout, stamp=stamp)
        found = re.search(r'starting at t = ([0-9.]+) s', status.message)
        assert found, f'no start time in the executing status: {status.message!r}'
        return float(found.group(1))

    def logs(self) -> str:
        text = ''
        for script in [self.sim] + self.controls:
            text += f'\n--- {script.log_path.name} ---\n' + script.log_path.read_text()[-2500:]
        return text


def pivots(positions: np.ndarray) -> np.ndarray:
    return KIN.fk_batch(positions)[:, :3]


def drift(positions: np.ndarray) -> float:
    p = pivots(positions)
    return float(np.linalg.norm(p - p[0], axis=1).max())


@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    g = Graph(tmp_path_factory.mktemp('control'), fresh_domain())
    try:
        g.listener.wait_for(lambda: len(g.listener.get('/joint_states')) > 0, 90.0,
                            'the first joint state (is the simulator starting?)' + g.logs())
        g.start_control()
        g.wait_status('holding', 60.0)
        yield g
    finally:
        g.listener.close()
        codes = [script.stop(signal.SIGTERM) for script in reversed(g.controls)]
        rc = g.sim.stop(signal.SIGTERM)
        assert all(code in (0, 143) for code in codes), f'start_control.sh: {codes}' + g.logs()
        assert rc in (0, 143), f'start_sim.sh ended with {rc}' + g.logs()


# --- the tests -----------------------------------------------------------------------------------
def test_holds_a_full_bucket_still_for_10_s(graph):
    t0 = graph.now() + 0.1
    graph.wait_until(t0 + 10.0, 'holding')
    stamps, q, _ = graph.joints(t0, t0 + 10.0)
    assert len(stamps) >= 950, f'{len(stamps)} joint states in 10 s'
    moved = drift(q)
    commands = graph.command_times(t0, t0 + 10.0)
    gaps = np.diff(np.concatenate(([t0], commands, [t0 + 10.0])))
    print(f'\nholding 10 s with a full bucket: pivot drift {moved * 100:.2f} cm, '
          f'{len(commands)} commands, longest gap {gaps.max() * 1e3:.0f} ms of sim time')
    assert moved <= 0.01
    # Commands flow the whole time (one per joint state: 1000 in 10 s on an idle machine), and
    # never stop for as long as the brakes' 0.2 s timeout.
    assert len(commands) >= 500
    assert gaps.max() < 0.2
    payload = graph.listener.get('/sim/payload')[-1]
    assert payload.in_bucket == payload.total >= 100
    assert graph.statuses()[-1].state == 'holding'


def _set_gain(graph, name: str, values) -> object:
    value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                           double_array_value=[float(v) for v in values])
    request = SetParameters.Request(parameters=[Parameter(name=name, value=value)])
    return graph.listener.call(SetParameters, '/joint_controller/set_parameters',
                               request).results[0]


def test_gains_change_while_running_and_bad_values_are_refused(graph):
    kd = [1.5e6, 2.5e6, 6.0e5, 5.0e4]
    for bad, words in (([1.5e6, -2.5e6, 6.0e5, 5.0e4], 'negative'),
                       ([1.5e6, math.nan, 6.0e5, 5.0e4], 'finite'),
                       ([1.5e6, 2.5e6, 6.0e5], '4 values')):
        result = _set_gain(graph, 'kd', bad)
        print(f'\nkd = {bad}: refused: {result.reason}')
        assert not result.successful and words in result.reason and 'kd' in result.reason
    # A good value is taken while the arm is held (the same gains, so later tests are unchanged).
    t0 = graph.now()
    assert _set_gain(graph, 'kd', [v * 1.0 for v in kd]).successful
    graph.wait_until(t0 + 0.5, 'holding on')
    assert 'new gains' in graph.controls[0].log_path.read_text()
    assert len(graph.command_times(t0 + 0.1, t0 + 0.5)) > 10


def _small_move(start, t_end=3.0, n=301):
    t = np.linspace(0.0, t_end, n)
    return (t,) + cylindrical_plan(t, start, r_moves=[(0.0, t_end, 6.5)],
                                   z_moves=[(0.0, t_end, start[2] + 0.3)])


@pytest.mark.parametrize('case, words', [
    ('out_of_reach', ('point 40', 'out of reach')),
    ('nan', ('point 25', 'nan')),
    ('too_fast', ('over its limit', 'rad/s')),
])
def test_bad_plans_are_rejected_before_any_motion(graph, case, words):
    q_before = graph.latest_q()
    start = KIN.fk(q_before)
    if case == 'too_fast':
        t, pos, vel, acc = _small_move(start, t_end=0.3, n=31)
    else:
        t, pos, vel, acc = _small_move(start)
    if case == 'out_of_reach':
        pos[40, :3] = [12.0, 0.0, 3.0]
    elif case == 'nan':
        pos[25, 2] = math.nan
    sent = graph.now()
    stamp = graph.send(t, pos, vel, acc, lead=0.2)
    status = graph.wait_status('rejected', 20.0, stamp=stamp)
    print(f'\n{case}: {status.message}')
    for w in words:
        assert w in status.message
    graph.wait_until(stamp + 1.0, 'after the refused plan')
    _, q, _ = graph.joints(sent)
    assert np.abs(q - q_before).max() < 1e-3, 'the arm moved on a refused plan'
    assert drift(np.vstack([q_before, q])) < 0.005
    assert not [m for m in graph.statuses(stamp=stamp) if m.state == 'executing']


CONTROLLER_MONITORS = ('joint_states rate', 'control step latency', 'inputs ignored',
                       'control steps failed', 'supervisor')
FOLLOWER_MONITORS = ('plan check latency', 'plans refused')


def test_diagnostics_count_refused_plans_and_time_the_control_step(graph):
    """/diagnostics of both control nodes: a refused plan is counted with its reason (an
    answer: OK); the plan check and the control step are timed; the joint state rate is
    measured in sim time; the supervisor's state is reported."""
    lst = graph.listener
    t, pos, vel, acc = _small_move(KIN.fk(graph.latest_q()))
    pos[25, 2] = math.nan
    stamp = graph.send(t, pos, vel, acc, lead=0.2)
    refusal = graph.wait_status('rejected', 20.0, stamp=stamp).message

    def newest(node, monitors):
        arrays = node_diagnostics(lst.get('/diagnostics'), node, monitors)
        return arrays[-1] if arrays else None

    def reported() -> bool:
        d = newest('trajectory_follower', FOLLOWER_MONITORS)
        return d is not None and d['plans refused'][2].get('last reason') == refusal
    lst.wait_for(reported, 60.0, 'the refused plan on /diagnostics' + graph.logs())
    follower = newest('trajectory_follower', FOLLOWER_MONITORS)
    lst.wait_for(lambda: newest('joint_controller', CONTROLLER_MONITORS) is not None, 60.0,
                 "the joint controller's /diagnostics")
    controller = newest('joint_controller', CONTROLLER_MONITORS)
    print(f'\nfollower: {follower}\ncontroller: {controller}')
    assert follower['plans refused'][0] == 0 and int(follower['plans refused'][2]['refused']) >= 1
    assert 'p50 [ms]' in follower['plan check latency'][2]
    assert 'p50 [ms]' in controller['control step latency'][2]
    assert controller['control steps failed'][0] == 0
    assert controller['supervisor'][0] == 0 and controller['supervisor'][2]['state'] in (
        'holding', 'rejected', 'done')
    assert float(controller['joint_states rate'][2]['rate [Hz]']) > 0.0


def test_tracks_a_swing_and_dump_with_a_full_bucket(graph):
    payload = graph.listener.get('/sim/payload')[-1]
    assert payload.in_bucket == payload.total, 'the bucket is not full'
    start = KIN.fk(graph.latest_q())
    t = np.linspace(0.0, SWING_DUMP_S, int(SWING_DUMP_S * 100) + 1)
    pos, vel, acc = swing_dump(start, t)
    stamp = graph.send(t, pos, vel, acc)
    began = graph.started(stamp)
    done = graph.wait_status('done', 10.0 * SWING_DUMP_S + 30.0, stamp=stamp)
    graph.wait_until(began + SWING_DUMP_S + 1.0, 'settling after the plan')

    stamps, q, _ = graph.joints(began, began + SWING_DUMP_S)
    assert len(stamps) >= 0.95 * SWING_DUMP_S * 100
    ref, _, _ = swing_dump(start, stamps - began)
    got = KIN.fk_batch(q)
    err = np.linalg.norm(got[:, :3] - ref[:, :3], axis=1)
    pitch = np.degrees(np.abs(got[:, 3] - ref[:, 3]))
    rms = float(np.sqrt(np.mean(err**2)))
    final = float(err[-1])
    later, q_later, _ = graph.joints(began + SWING_DUMP_S, began + SWING_DUMP_S + 1.0)
    settled = float(np.linalg.norm(KIN.fk_batch(q_later)[-1, :3] - pos[-1, :3]))
    counts = [m for m in graph.listener.get('/sim/payload') if stamp_s(m.header.stamp) >= began]
    before_dump = [m.in_bucket for m in counts
                   if stamp_s(m.header.stamp) <= began + DUMP_START_S]
    print(f'\nswing and dump, {SWING_DUMP_S} s, bucket full: RMS {rms * 100:.2f} cm, max '
          f'{err.max() * 100:.2f} cm, final {final * 100:.2f} cm (1 s later {settled * 100:.2f}'
          f' cm), pitch max {pitch.max():.2f} deg; payload in bucket {before_dump[-1]} before '
          f'the dump, {counts[-1].in_bucket} after, {counts[-1].in_truck} in the truck\n'
          f'control says: {done.message}')
    assert rms <= 0.05
    assert final <= 0.02
    assert pitch.max() <= 2.0
    _, q_all, _ = graph.joints(began, began + SWING_DUMP_S + 1.0)
    for j in (1, 2, 3):
        assert KIN.lower[j] <= q_all[:, j].min() and q_all[:, j].max() <= KIN.upper[j], \
            KIN.joint_names[j]
    # The load stayed in while q was near pi, and left when q was lowered.
    assert min(before_dump) == payload.total
    assert counts[-1].in_bucket <= 0.5 * payload.total


ESTOP_AT = 0.08  # [rad/s] the swing speed at which the test engages the emergency stop


def test_emergency_stop_stops_refuses_plans_and_releases(graph):
    """Engaged from this process once the arm is seen swinging fast; released by the user's
    command (estop off). When the stop engages is decided by what /joint_states shows, in sim
    time, never by how fast a process starts."""
    start = KIN.fk(graph.latest_q())
    # 0.6 rad in 12 s: the swing passes ESTOP_AT at 4.3 s (peak 0.094 rad/s at 6 s) and stays
    # over 0.05 rad/s until 9.1 s, so the stop may take 4.8 s of sim time to engage.
    t = np.linspace(0.0, 12.0, 1201)
    phi = math.atan2(start[1], start[0])
    pos, vel, acc = cylindrical_plan(t, start, phi_moves=[(0.0, 12.0, phi - 0.6)])
    client = graph.listener.node.create_client(SetBool, '/control/emergency_stop')
    assert client.wait_for_service(timeout_sec=30.0), 'no /control/emergency_stop' + graph.logs()
    stamp = graph.send(t, pos, vel, acc, lead=0.3)
    began = graph.started(stamp)

    def swinging_fast() -> bool:
        js = graph.listener.get('/joint_states')
        return bool(js) and stamp_s(js[-1].header.stamp) > began \
            and abs(js[-1].velocity[0]) >= ESTOP_AT
    graph.listener.wait_for(swinging_fast, 60.0, f'the swing to reach {ESTOP_AT} rad/s')
    seen = graph.now()
    answer = client.call(SetBool.Request(data=True), timeout_sec=10.0)
    graph.listener.node.destroy_client(client)
    assert answer is not None and answer.success and 'engaged' in answer.message, answer
    engaged = stamp_s(graph.wait_status('estop', 10.0, since=began).header.stamp)
    graph.wait_until(engaged, 'the joint states up to the stop')
    moving = graph.joints(engaged - 0.1, engaged)[2]
    print(f'\nemergency stop: {ESTOP_AT} rad/s seen at {seen - began:.2f} s of the plan, '
          f'engaged {engaged - seen:.3f} s of sim time later at '
          f'{np.abs(moving[:, 0]).max():.3f} rad/s')
    assert np.abs(moving[:, 0]).max() > 0.05, 'the arm was not moving when the stop engaged'
    graph.wait_until(engaged + 2.0, 'the stop')
    _, q_stop, qd_stop = graph.joints(engaged + 0.8, engaged + 2.0)
    late = graph.command_times(engaged + 0.7)
    stop_distance = np.linalg.norm(pivots(q_stop[:1]) - pivots(graph.joints(engaged)[1][:1]))
    print(f'stopped within {stop_distance * 100:.1f} cm; {len(late)} '
          f'commands after 0.7 s; under the brakes: drift {drift(q_stop) * 100:.2f} cm, joint '
          f'speeds up to {np.abs(qd_stop).max():.4f} rad/s')
    assert len(late) == 0, 'commands still flow after the emergency stop'
    assert drift(q_stop) < 0.005

    # A plan is refused while it is engaged, and nothing moves.
    here = KIN.fk(graph.latest_q())
    t2, p2, v2, a2 = _small_move(here)
    refused = graph.send(t2, p2, v2, a2, lead=0.2)
    status = graph.wait_status('rejected', 10.0, stamp=refused)
    assert 'emergency stop' in status.message
    graph.wait_until(refused + 0.5, 'after the refused plan')
    assert len(graph.command_times(engaged + 0.7)) == 0

    # Released from a script, as a person or a supervisor would.
    before = graph.now()
    cli = subprocess.run([str(ESTOP_CLI), 'off'], env=graph.env, capture_output=True,
                         text=True, timeout=60)
    assert cli.returncode == 0 and 'released' in cli.stdout, cli.stdout + cli.stderr
    released = stamp_s(graph.wait_status('holding', 10.0, since=before).header.stamp)
    graph.wait_until(released + 1.5, 'holding after the release')
    _, q_held, _ = graph.joints(released, released + 1.5)
    commands = graph.command_times(released + 0.2, released + 1.5)
    print(f'released: {len(commands)} commands in 1.3 s, drift {drift(q_held) * 100:.2f} cm')
    assert len(commands) >= 60
    # The hand-over from the brakes: the feed-forward still assumes payload_kg (the bucket is
    # empty by now) until the integrator catches up; 0.6-0.7 cm measured.
    assert drift(q_held) < 0.02


def test_watchdog_stops_the_motion_when_joint_states_stop(graph):
    """Control on relayed joint states: the relay stops, the watchdog acts; it comes back."""
    main = graph.controls[0]
    assert main.stop(signal.SIGTERM) in (0, 143), graph.logs()
    graph.relay_on = True
    since = graph.now()
    graph.start_control('-r', f'joint_states:={RELAYED}')
    graph.wait_status('holding', 60.0, since=since)
    start = KIN.fk(graph.latest_q())
    t = np.linspace(0.0, 5.0, 501)
    phi = math.atan2(start[1], start[0])
    pos, vel, acc = cylindrical_plan(t, start, phi_moves=[(0.0, 5.0, phi + 0.5)])
    stamp = graph.send(t, pos, vel, acc, lead=0.3)
    graph.wait_until(graph.started(stamp) + 1.5, 'the arm swinging')

    graph.relay_on = False
    cut = graph.now()
    status = graph.wait_status('watchdog', 10.0, since=cut)
    tripped = stamp_s(status.header.stamp)
    print(f'\nwatchdog after {tripped - cut:.2f} s of sim time: {status.message}')
    # watchdog_timeout 0.1 s + the 20 ms watchdog period; the rest is this process's relay lag.
    assert tripped - cut <= 0.5
    graph.wait_until(cut + 1.5, 'the brakes')
    assert len(graph.command_times(cut + 0.1)) == 0, 'commands went on without joint states'
    _, q_braked, qd_braked = graph.joints(cut + 0.5, cut + 1.5)
    print(f'under the brakes: drift {drift(q_braked) * 100:.2f} cm, joint speeds up to '
          f'{np.abs(qd_braked).max():.4f} rad/s')
    assert drift(q_braked) < 0.005

    graph.relay_on = True
    back = graph.now()
    graph.wait_status('holding', 10.0, since=back, words='back')
    graph.wait_until(back + 1.5, 'holding again')
    _, q_held, _ = graph.joints(back, back + 1.5)
    commands = graph.command_times(back + 0.3, back + 1.5)
    print(f'joint states back: {len(commands)} commands in 1.2 s, drift '
          f'{drift(q_held) * 100:.2f} cm')
    assert len(commands) >= 60
    # The hand-over from the brakes: the feed-forward still assumes payload_kg (the bucket is
    # empty by now) until the integrator catches up; 0.6-0.7 cm measured.
    assert drift(q_held) < 0.02
