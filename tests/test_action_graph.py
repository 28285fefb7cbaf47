"""The load as a ROS 2 action, from another process: /excavator/load_truck over the real graph.

The simulator (lasers, no stereo), perception (lasers), the planner (a library learned here
from the shipped demonstrations), control and the task node, each from its own script; this
pytest process is the action's client and listens. Order matters (one graph for the module):
goals refused with a reason, then a whole load with its feedback (which empties the bucket),
then a load canceled mid-swing, which must end with the arm at rest and held by the brakes.

Every wait is on what is observed, in sim time; the wall-time bounds only end a hung test.
The simulator runs at real-time factor 1: control's latency is fixed in wall time (see
test_control_graph.py).
"""
import math
import threading

from action_msgs.msg import GoalStatus
from excavator_common.spin import in_executor
from excavator_common.timeutil import stamp_s
from excavator_description.kinematics import ExcavatorKinematics
from excavator_interfaces.action import LoadTruck
from excavator_interfaces.msg import ControlStatus
from graph import fresh_domain, LoadGraph
import numpy as np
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
Fb = LoadTruck.Feedback
COMMAND_TIMEOUT = 0.2  # [s] the simulator's (sim.yaml): no command for this long, brakes hold
STOP_TIME = 0.5        # [s] control's estop_stop_time: the longest damping to rest
SWINGING = 0.15        # [rad/s] the test cancels mid-swing: swinging at least this fast,
SWUNG = 0.4            # [rad] this far from where the load began (the truck is ~80 deg away)


class Graph(LoadGraph):
    def __init__(self, tmp, domain: int):
        super().__init__(tmp, domain, 'action_test', ['-p', 'truck_pose:=[1.0, 6.0, 0.0]'])
        lst = self.listener
        lst.record(Clock, '/clock', RELIABLE, keep=200)
        lst.record(JointState, '/joint_states', RELIABLE, keep=6000)
        lst.record(ControlStatus, '/control/status', LATCHED, keep=3000)
        self.lock = threading.Lock()
        self.commands = []  # sim time at receipt [s]
        lst.node.create_subscription(Float64MultiArray, '/effort_controller/commands',
                                     self._on_command, RELIABLE)

    def _on_command(self, msg) -> None:
        with self.lock:
            self.commands.append(self.listener.sim_now())

    def command_times(self, t0: float, t1: float = math.inf) -> np.ndarray:
        with self.lock:
            return np.array([t for t in self.commands if t0 <= t <= t1])

    def cancel(self, handle) -> None:
        done = in_executor(self.listener.node, handle.cancel_goal_async)
        self.wait_for(done.done, 120.0, 'the cancel to be answered')


@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    g = Graph(tmp_path_factory.mktemp('action'), fresh_domain())
    try:
        g.ready((('load_left', 'demo_load_left'), ('return_left', 'demo_return_left')))
        yield g
    finally:
        g.close()


def test_goals_are_refused_with_a_reason(graph):
    for goal, code, words in (
            (LoadTruck.Goal(passes=0, target_mass_kg=0.0), LoadTruck.Result.ERROR_INVALID_GOAL,
             'give passes > 0, or target_mass_kg > 0'),
            (LoadTruck.Goal(passes=1, primitive='load_up'), LoadTruck.Result.ERROR_INVALID_GOAL,
             "unknown primitive 'load_up'")):
        _, future, _ = graph.send(goal)
        res = graph.result(future, 10.0, 'a refusal')
        assert res.status == GoalStatus.STATUS_ABORTED, res
        assert res.result.error_code == code and not res.result.success
        assert words in res.result.message, res.result.message


def test_a_whole_load_with_feedback_in_every_phase(graph):
    _, future, published = graph.send(LoadTruck.Goal(passes=1))
    # A second goal while the first runs is refused: busy.
    graph.wait_for(lambda: any(f.phase == Fb.PHASE_LOAD for f in published()), 120.0,
                   'the load')
    _, second, _ = graph.send(LoadTruck.Goal(passes=1))
    busy = graph.result(second, 10.0, 'the busy refusal')
    assert busy.status == GoalStatus.STATUS_ABORTED
    assert busy.result.error_code == LoadTruck.Result.ERROR_BUSY
    assert 'another load_truck goal is running' in busy.result.message
    res = graph.result(future, 120.0, 'the whole load')
    r = res.result
    print(f'\nresult: {r.message}; cycle {list(r.cycle_times)} s, load {list(r.load_times)} s, '
          f'tracking RMS {r.tracking_rms * 100:.2f} cm, max {r.tracking_max * 100:.2f} cm, '
          f'final {r.final_error * 100:.2f} cm')
    assert res.status == GoalStatus.STATUS_SUCCEEDED and r.success, r.message + graph.logs()
    assert r.error_code == LoadTruck.Result.ERROR_NONE
    assert r.passes == r.passes_goal == 1 and r.primitive == 'load_left'
    assert r.bed_mass_kg == pytest.approx(1600.0)
    assert len(r.cycle_times) == 1 and 5.0 < r.cycle_times[0] < 20.0
    assert 0.0 < r.load_times[0] < r.cycle_times[0]
    assert 0.0 < r.tracking_rms <= r.tracking_max < 0.1 and r.final_error < 0.05
    # Every phase, in order, for pass 1 of 1; the mass estimate grows at the dump. (The last
    # feedback is published before the result, and may arrive after it: waited for.)
    graph.wait_for(lambda: any(f.phase == Fb.PHASE_PASS_DONE for f in published()), 30.0,
                   'the pass_done feedback')
    feedback = published()
    phases = []
    for f in feedback:
        if not phases or phases[-1] != f.phase:
            phases.append(f.phase)
    assert phases == [Fb.PHASE_PERCEIVE, Fb.PHASE_LOAD, Fb.PHASE_DUMP, Fb.PHASE_RETURN,
                      Fb.PHASE_PASS_DONE], phases
    assert {f.phase_name for f in feedback} == {'perceive', 'load', 'dump', 'return',
                                                'pass_done'}
    assert all(f.pass_number == 1 and f.passes_goal == 1 for f in feedback)
    assert all(f.bed_mass_kg == 0.0 for f in feedback if f.phase <= Fb.PHASE_DUMP)
    assert all(f.bed_mass_kg == 1600.0 for f in feedback if f.phase >= Fb.PHASE_RETURN)
    # The tracking error comes from control/status while the motions run.
    moving = [f for f in feedback if f.phase in (Fb.PHASE_LOAD, Fb.PHASE_RETURN)
              and 0.0 < f.progress < 1.0]
    assert moving and all(0.0 <= f.tracking_error < 0.2 for f in moving)
    assert max(f.tracking_error for f in moving) > 0.0


def test_a_cancel_mid_swing_stops_the_arm_and_the_brakes_hold(graph):
    lst = graph.listener
    since = lst.sim_now()
    handle, future, published = graph.send(LoadTruck.Goal(passes=1))

    def swinging() -> bool:
        executing = [m for m in lst.get('/control/status') if m.code == ControlStatus.EXECUTING
                     and stamp_s(m.header.stamp) > since]
        if not executing:
            return False
        t, q, qd = lst.joints(stamp_s(executing[0].header.stamp))
        return len(t) > 1 and abs(qd[-1, 0]) >= SWINGING and abs(q[-1, 0] - q[0, 0]) >= SWUNG
    graph.wait_for(swinging, 300.0, f'the load to swing {SWUNG} rad at {SWINGING} rad/s')
    seen = lst.sim_now()
    graph.cancel(handle)
    res = graph.result(future, 10.0, 'the canceled goal')
    assert res.status == GoalStatus.STATUS_CANCELED, res.result.message
    assert res.result.error_code == LoadTruck.Result.ERROR_CANCELED
    assert res.result.message.startswith('canceled in pass 1 (load): stopped at t =')
    graph.wait_for(lambda: any(f.phase == Fb.PHASE_STOPPING for f in published()), 30.0,
                   'the stopping feedback')
    stopped = [m for m in lst.get('/control/status') if m.code == ControlStatus.STOPPED
               and stamp_s(m.header.stamp) >= seen]
    assert stopped, 'control never said stopped'
    t_stop = stamp_s(stopped[0].header.stamp)
    _, _, qd_then = lst.joints(t_stop - 0.1, t_stop)
    print(f'\nstopped {t_stop - seen:.3f} s of sim time after the cancel was sent, the swing '
          f'at {np.abs(qd_then[:, 0]).max():.3f} rad/s')
    assert np.abs(qd_then[:, 0]).max() > 0.05, 'the arm was not swinging when it stopped'
    # Brought to rest within estop_stop_time, then nothing commanded (the brakes hold): watch
    # for 3 s of sim time.
    lst.wait_sim(t_stop + 3.0, 'the brakes holding')
    late = graph.command_times(t_stop + STOP_TIME + 0.1)
    assert len(late) == 0, f'{len(late)} effort commands after the stop'
    last = graph.command_times(t_stop - 1.0, t_stop + STOP_TIME + 0.1)
    assert len(last) and t_stop + 3.0 - last.max() > 10 * COMMAND_TIMEOUT
    t, q, qd = lst.joints(last.max() + COMMAND_TIMEOUT, t_stop + 3.0)
    pivots = KIN.fk_batch(q)[:, :3]
    drift = float(np.linalg.norm(pivots - pivots[0], axis=1).max())
    print(f'no commands for {t_stop + 3.0 - last.max():.2f} s; under the brakes the pivot moved '
          f'{drift * 100:.2f} cm, joint speeds up to {np.abs(qd).max():.4f} rad/s')
    assert len(t) > 100 and drift < 0.05
    assert np.abs(qd[-20:]).max() < 0.01, 'the arm is not at rest'
    assert lst.get('/control/status')[-1].code == ControlStatus.STOPPED
