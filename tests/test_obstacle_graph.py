"""Obstacles and people over the real graph: a pole avoided, a blocked swing refused, a person
walking in stopped and the load resumed, a truck moved during the swing.

The simulator (lasers, no stereo), perception (lasers: the truck and the obstacles), the planner
(a library learned here from the shipped demonstrations), control (with its protective field)
and the task node, each from its own script; this pytest process places the obstacles through
/mujoco_sim/set_obstacles, sends LoadTruck goals, and reads the simulator's ground truth
(/sim/clearance) to judge. Every wait is on what is observed, in sim time; the wall-time bounds
only end a hung test.
"""
import math

from excavator_common.timeutil import stamp_s
from excavator_dmp_planner.planner import Planner
from excavator_interfaces.action import LoadTruck
from excavator_interfaces.msg import Clearance, ControlStatus, LoadGoal, Obstacles, \
    PayloadStatus
from excavator_interfaces.srv import SetObstacles, SetTruckPose
from graph import fresh_domain, LoadGraph
import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                      history=HistoryPolicy.KEEP_LAST)
LATCHED = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
START = np.array([0.0, -0.60, 1.50, 2.20])      # the simulator's start joints [rad]
TRUCK = (1.0, 6.0, 0.0)


class Graph(LoadGraph):
    def __init__(self, tmp, domain: int):
        x, y, yaw = TRUCK
        super().__init__(tmp, domain, 'obstacle_test',
                         ['-p', f'truck_pose:=[{x}, {y}, {yaw}]', '-p', 'real_time_factor:=0.5'])
        lst = self.listener
        lst.record(Clock, '/clock', RELIABLE, keep=5000)
        lst.record(JointState, '/joint_states', RELIABLE, keep=6000, time_base=True)
        lst.record(ControlStatus, '/control/status', LATCHED, keep=3000, time_base=True)
        lst.record(Clearance, '/sim/clearance', RELIABLE, keep=5000, time_base=True)
        lst.record(Obstacles, '/perception/obstacles', RELIABLE, keep=50, time_base=True)
        lst.record(LoadGoal, '/truck/load_goal', LATCHED, keep=20, time_base=True)
        lst.record(PayloadStatus, '/sim/payload', RELIABLE, keep=50, time_base=True)

    def wait_sim(self, dt: float, what: str) -> None:
        end = self.listener.sim_now() + dt
        self.wait_for(lambda: self.listener.sim_now() >= end, 20.0 * dt + 60.0, what)

    def reset(self, obstacles=None) -> float:
        """Reset the sim (truck, full bucket, no obstacles), place the obstacles (x, y, r, h,
        vx, vy rows), and wait for perception's fresh goal and for it to see them; returns the
        sim time then."""
        before = self.listener.sim_now()
        self.listener.clear('/clock')   # (a sim at rest runs fast: look at every clock since)
        assert self.listener.call(Trigger, '/mujoco_sim/reset', Trigger.Request()).success
        # (before 0: no clock heard yet, as on a busy machine at the first reset: any clock
        # heard after the reset is of the new time base)
        self.wait_for(lambda: any(stamp_s(c.clock) < before or before <= 0.0
                                  for c in self.listener.get('/clock')), 60.0, 'the reset')
        # Sim time starts again from 0: what was recorded before has stamps of another run.
        for topic in ('/joint_states', '/control/status', '/sim/clearance', '/sim/payload',
                      '/perception/obstacles', '/truck/load_goal'):
            self.listener.clear(topic)
        if obstacles:
            cols = list(zip(*obstacles))
            req = SetObstacles.Request(x=cols[0], y=cols[1], radius=cols[2], height=cols[3],
                                       vx=cols[4], vy=cols[5])
            res = self.listener.call(SetObstacles, '/mujoco_sim/set_obstacles', req)
            assert res.success, res.message
        t0 = self.listener.sim_now()
        want = 0 if obstacles is None else sum(1 for o in obstacles if o[4] == o[5] == 0.0)

        def ready():
            goals = [g for g in self.listener.get('/truck/load_goal')
                     if stamp_s(g.header.stamp) > t0 + 0.5]
            seen = [o for o in self.listener.get('/perception/obstacles')
                    if stamp_s(o.header.stamp) > t0 + 0.5]
            return goals and seen and len(seen[-1].x) >= min(want, 1)
        self.wait_for(ready, 120.0, 'a fresh dump goal and the obstacles perceived')
        return self.listener.sim_now()

    def goal(self):
        goals = self.listener.get('/truck/load_goal')
        return np.asarray(goals[-1].goal, dtype=float)

    def load(self):
        """Send a one-pass load; returns the future of its result and its feedback so far."""
        _, future, feedback = self.send(LoadTruck.Goal(passes=1))
        return future, feedback

    def outcome(self, future, sim_bound: float = 120.0):
        return self.result(future, sim_bound, 'the result').result

    def clearance_since(self, t0: float):
        """(least machine-obstacle distance [m], obstacle contacts, truck contacts) since t0."""
        cs = [c for c in self.listener.get('/sim/clearance') if stamp_s(c.header.stamp) >= t0]
        assert cs, 'no /sim/clearance'
        return (min(c.machine_obstacle for c in cs),
                max(c.machine_obstacle_contacts for c in cs),
                max(c.machine_truck_contacts for c in cs))

    def statuses_since(self, t0: float):
        return [m for m in self.listener.get('/control/status')
                if stamp_s(m.header.stamp) >= t0]


@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    g = Graph(tmp_path_factory.mktemp('obstacles'), fresh_domain())
    try:
        g.ready((('load_left', 'demo_load_left'), ('return_left', 'demo_return_left')))
        g.planner = Planner(str(g.tmp / 'library'))
        yield g
    finally:
        g.close()


def _path_point(g, share: float):
    """Where the load's pivot passes at a share of its path (x, y), from the same planner and
    library as the graph's, to the perceived goal."""
    res = g.planner.plan('load_left', joints=START, goal=g.goal(), timing='optimal')
    assert res.success, res.message
    return res.plan.pos[int(share * (len(res.plan.t) - 1)), :2]


def test_a_pole_in_the_swing_is_avoided(graph):
    """A pole 0.8 m out from where the pivot passes: the bucket, which reaches out past its
    pivot, would come within the clearance. The lasers see the pole but not its top (assumed
    10 m): the plan goes round it, the pivot pulled in."""
    graph.reset()
    xy = _path_point(graph, 0.45)
    xy = xy + 0.8 * xy / np.linalg.norm(xy)
    t0 = graph.reset([(float(xy[0]), float(xy[1]), 0.3, 4.5, 0.0, 0.0)])
    future, feedback = graph.load()
    res = graph.outcome(future)
    assert res.success, res.message
    texts = [f.text for f in feedback()]
    assert any('bent (' in t for t in texts), texts
    least, hits, truck_hits = graph.clearance_since(t0)
    print(f'\npole avoided: least machine-pole clearance {least:.2f} m (ground truth)')
    assert hits == 0 and truck_hits == 0 and least > 0.05


def test_a_blocked_swing_is_refused_with_the_obstacle_and_its_distance(graph):
    graph.reset()
    xy = _path_point(graph, 0.45)
    u = xy / np.linalg.norm(xy)
    # Three tall poles side by side from beside the house out to 6.1 m, under the boom and the
    # stick: nothing of the arm can pass. (Shorter than a truck's side, and away from it: a
    # longer wall nearer the truck is taken for the truck by perception's fit.)
    wall = [(float(u[0] * r), float(u[1] * r), 0.5, 8.0, 0.0, 0.0)
            for r in np.arange(3.6, 6.0, 1.0)]
    t0 = graph.reset(wall)
    _, q0, _ = graph.listener.joints(t0 - 0.5, t0)
    future, _ = graph.load()
    res = graph.outcome(future)
    assert not res.success and res.error_code == LoadTruck.Result.ERROR_PLANNING, res.message
    assert 'obstacle' in res.message and 'bends tried' in res.message, res.message
    _, q1, _ = graph.listener.joints(graph.listener.sim_now() - 0.5)
    assert np.abs(q1[-1] - q0[-1]).max() < 0.01, 'the arm moved'
    assert graph.clearance_since(t0)[1] == 0


def test_a_person_walking_in_stops_the_arm_then_the_load_resumes(graph):
    t0 = graph.reset()
    xy = _path_point(graph, 0.55)
    u = xy / np.linalg.norm(xy)
    future, feedback = graph.load()
    # Once the load runs, a person walks out from beside the house across the bucket's way
    # (the simulator runs at half real time here: this process's reaction, in wall time, costs
    # half as much sim time).
    graph.wait_for(lambda: any(s.code == ControlStatus.EXECUTING
                               for s in graph.statuses_since(t0)), 120.0, 'the load running')
    start = 3.5 * u
    req = SetObstacles.Request(x=[float(start[0])], y=[float(start[1])], radius=[0.3],
                               height=[1.8], vx=[float(1.4 * u[0])], vy=[float(1.4 * u[1])])
    assert graph.listener.call(SetObstacles, '/mujoco_sim/set_obstacles', req).success
    res = graph.outcome(future)
    statuses = graph.statuses_since(t0)
    stops = [s for s in statuses if s.code == ControlStatus.PROTECTIVE]
    assert stops, 'no protective stop'
    assert 'obstacle' in stops[0].message
    t_stop = stamp_s(stops[0].header.stamp)
    # At rest under the brakes (bench_stop.py: within 0.85 s from full swing speed) before the
    # load goes on, and only once the field has been clear for field_clear_time (1 s).
    again = [s for s in statuses if s.code == ControlStatus.EXECUTING
             and stamp_s(s.header.stamp) > t_stop]
    assert again, 'the load never went on'
    t_again = stamp_s(again[0].header.stamp)
    t, _, qd = graph.listener.joints(t_stop, t_again)
    rest = t[np.all(np.abs(qd) < 0.01, axis=1)]
    assert len(rest) and rest[0] - t_stop < 1.0, 'not at rest within 1 s of the stop'
    assert t_again - t_stop >= 1.0
    print(f'\nperson: at rest {rest[0] - t_stop:.2f} s after the protective stop, going on '
          f'{t_again - t_stop:.2f} s after it')
    assert res.success, res.message
    assert any('again, from where the protective stop left the arm' in f.text
               for f in feedback())
    least, hits, truck_hits = graph.clearance_since(t0)
    print(f'\nperson: protective stop at t = {t_stop:.2f} s ({stops[0].message}); least '
          f'clearance {least:.2f} m (ground truth)')
    assert hits == 0 and truck_hits == 0


def test_a_truck_moved_during_the_swing_is_followed(graph):
    t0 = graph.reset()
    future, feedback = graph.load()
    graph.wait_for(lambda: any(s.code == ControlStatus.EXECUTING
                               for s in graph.statuses_since(t0)), 120.0, 'the load running')
    graph.wait_sim(1.5, 'the swing under way')
    req = SetTruckPose.Request()
    req.pose.position.x, req.pose.position.y = TRUCK[0] + 1.0, TRUCK[1]
    req.pose.orientation.w = 1.0
    assert graph.listener.call(SetTruckPose, '/mujoco_sim/set_truck_pose', req).success
    res = graph.outcome(future)
    assert res.success, res.message
    texts = [f.text for f in feedback()]
    assert any('the truck moved' in t for t in texts), texts
    payload = graph.listener.get('/sim/payload')[-1]
    share = payload.in_truck / payload.total
    _, _, truck_hits = graph.clearance_since(t0)
    print(f'\ntruck moved 1 m mid-swing: {100 * share:.0f} % in the bed, no contact')
    assert truck_hits == 0 and share >= 0.95
    assert math.isclose(res.goal[0], graph.goal()[0], abs_tol=0.05)
