"""The planner as a user starts it: scripts/start_planner.sh beside scripts/start_sim.sh.

Separate processes, real DDS. The services are called from this pytest process and through the
user's own commands (scripts/learn.sh, scripts/plan_load.sh).
"""
import json
import math
import re
import signal
import subprocess
import time

from diagnostic_msgs.msg import DiagnosticArray
from excavator_common.timeutil import stamp_s, to_stamp
from excavator_description.kinematics import ExcavatorKinematics
from excavator_dmp_planner.demo import LOADING_GOAL, LOADING_START, preprocess
from excavator_dmp_planner.demo_bag import read_demo
from excavator_dmp_planner.synthetic_bag import demo_joints, write_bag
from excavator_interfaces.msg import LoadGoal
from excavator_interfaces.srv import LearnFromBag, ListPrimitives, PlanLoad
from graph import DIAGNOSTICS_QOS, fresh_domain, Listener, node_diagnostics, ROOT, ros_env, Script
import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('planner')
    domain = fresh_domain()
    env = ros_env(domain)
    kin = ExcavatorKinematics()
    bag = ROOT / 'bags' / 'synthetic_load_left'  # shipped; see bags/README.md
    sim = Script(['start_sim.sh', '--no-stereo', '--no-lasers'], env, tmp / 'sim.log')
    planner = Script(['start_planner.sh', '--library', str(tmp / 'library')], env,
                     tmp / 'planner.log')
    listener = Listener('planner_test', domain)
    listener.record(Clock, '/clock', RELIABLE, keep=10)
    listener.record(JointState, '/joint_states', RELIABLE, keep=10)
    listener.record(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS, keep=200)
    try:
        listener.wait_for(lambda: listener.get('/joint_states'), 60.0, 'the simulator')
        yield {'listener': listener, 'bag': bag, 'tmp': tmp, 'env': env, 'kin': kin,
               'planner': planner}
    finally:
        listener.close()
        for script in (planner, sim):
            rc = script.stop(signal.SIGTERM)
            assert rc in (0, -15, 143), f'{script.log_path.name} ended {rc}:\n{script.output()}'


def _plan(listener, **fields) -> PlanLoad.Response:
    req = PlanLoad.Request()
    for key, value in fields.items():
        setattr(req, key, np.asarray(value, dtype=float) if key in ('start', 'goal') else value)
    return listener.call(PlanLoad, '/dmp_planner/plan_load', req, timeout=30.0)


def test_an_empty_library_is_refused(graph):
    res = _plan(graph['listener'], primitive='load_left', use_start=True, start=LOADING_START,
                use_goal=True, goal=LOADING_GOAL)
    assert not res.success and 'empty' in res.message


def test_learn_from_a_bag_over_dds(graph):
    req = LearnFromBag.Request(bag_path=str(graph['bag']), name='load_left', topic='')
    res = graph['listener'].call(LearnFromBag, '/dmp_planner/learn_from_bag', req, 60.0)
    assert res.success, res.message
    assert res.samples > 400
    assert 0.0 < res.fit_rms < 0.005
    listing = graph['listener'].call(ListPrimitives, '/dmp_planner/list_primitives',
                                     ListPrimitives.Request())
    assert list(listing.names) == ['load_left']
    assert listing.tau[0] > 3.0 and str(graph['bag']) in listing.sources[0]
    assert (graph['tmp'] / 'library' / 'load_left.json').is_file()


def test_the_learned_primitive_reproduces_the_shipped_demonstration(graph):
    """Plan with the demo's own start and goal: within 1 cm RMS of the demonstrated path.

    The demonstration is taken as learning sees it: resampled, smoothed and with the idle time
    before and after the motion trimmed (demo.preprocess).
    """
    raw = read_demo(str(graph['bag']), kinematics=graph['kin'])
    demo = preprocess(raw.t, raw.task)
    res = _plan(graph['listener'], primitive='load_left', use_start=True, start=demo.pos[0],
                use_goal=True, goal=demo.pos[-1])
    assert res.success, res.message
    n = len(res.trajectory.time_from_start)
    pos = np.asarray(res.trajectory.positions).reshape(n, 4)
    t = np.asarray(res.trajectory.time_from_start)
    planned = np.column_stack([np.interp(demo.t, t, pos[:, k]) for k in range(3)])
    rms = np.sqrt(np.mean(np.sum((planned - demo.pos[:, :3]) ** 2, axis=1)))
    assert rms <= 0.01, f'reproduction RMS {rms * 1000:.1f} mm'


def test_plan_between_given_start_and_goal(graph):
    goal = [1.5, 5.5, 4.4, 1.2]
    res = _plan(graph['listener'], primitive='load_left', use_start=True, start=LOADING_START,
                use_goal=True, goal=goal)
    assert res.success, res.message
    traj = res.trajectory
    n = len(traj.time_from_start)
    assert list(traj.dims) == ['x', 'y', 'z', 'q'] and traj.header.frame_id == 'base_link'
    assert len(traj.positions) == len(traj.velocities) == len(traj.accelerations) == 4 * n
    pos = np.asarray(traj.positions).reshape(n, 4)
    assert np.allclose(pos[0], LOADING_START)
    assert np.linalg.norm(pos[-1, :3] - goal[:3]) <= 1e-3 and abs(pos[-1, 3] - goal[3]) <= 2e-3
    assert np.all(np.diff(traj.time_from_start) > 0)


def test_the_optimal_timing_over_dds(graph):
    goal = [1.5, 5.5, 4.4, 1.2]
    ask = dict(primitive='load_left', use_start=True, start=LOADING_START, use_goal=True,
               goal=goal)
    demo = _plan(graph['listener'], **ask)
    fast = _plan(graph['listener'], timing=PlanLoad.Request.TIMING_OPTIMAL, **ask)
    assert demo.success and fast.success, (demo.message, fast.message)
    for res in (demo, fast):
        assert res.duration == pytest.approx(res.trajectory.time_from_start[-1])
        assert 0.0 < res.duration_bound <= res.duration
        assert res.time_over_bound == pytest.approx(res.duration / res.duration_bound)
    assert fast.duration < demo.duration and fast.time_over_bound < 1.15
    assert 'optimal timing' in fast.message
    pos = np.asarray(fast.trajectory.positions).reshape(-1, 4)
    assert np.allclose(pos[0], LOADING_START) and np.linalg.norm(pos[-1, :3] - goal[:3]) < 1e-3
    # A timing that does not exist: refused with the two that do, and the node keeps serving.
    bad = _plan(graph['listener'], timing=7, **ask)
    assert not bad.success and 'TIMING_OPTIMAL (1), got 7' in bad.message
    assert _plan(graph['listener'], timing=PlanLoad.Request.TIMING_OPTIMAL, **ask).success


def test_plan_from_the_current_joints(graph):
    # The planner's own subscription may match the simulator after this process's did (DDS
    # discovery on a loaded machine): wait until the planner says it has a joint state.
    answers = []

    def planned() -> bool:
        answers.append(_plan(graph['listener'], primitive='load_left', use_goal=True,
                             goal=LOADING_GOAL))
        return 'no joint state received yet' not in answers[-1].message
    graph['listener'].wait_for(planned, 60.0, "the planner's first joint state")
    res = answers[-1]
    joints = np.asarray(graph['listener'].get('/joint_states')[-1].position)
    assert res.success, res.message
    pos0 = np.asarray(res.trajectory.positions[:4])
    assert np.allclose(pos0, graph['kin'].fk(joints), atol=1e-3)


def _plan_on_goal(listener, pub, msg, age: float, shows, what: str) -> PlanLoad.Response:
    """Publish the goal `msg` stamped `age` [s] of sim time before now and call plan_load on
    the perceived goal, until the answer shows (`shows(res)`) that the planner planned on this
    goal: the latched goal reaches the planner asynchronously. The stamp is renewed on each try,
    so that how long a try takes in wall time does not age the goal."""
    res = None
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        msg.header.stamp = to_stamp(listener.sim_now() - age)
        pub.publish(msg)
        res = _plan(listener, use_start=True, start=LOADING_START)
        if shows(res):
            return res
    raise AssertionError(f'the planner never planned on {what}; last answer: {res.message}')


def test_plan_to_the_perceived_goal_chooses_by_side(graph):
    listener = graph['listener']
    pub = listener.node.create_publisher(LoadGoal, '/truck/load_goal', LATCHED)
    # Sim time must be past 10 s to stamp a goal 10 s old.
    listener.wait_sim(11.0, 't > 11 s')
    listener.wait_for(lambda: pub.get_subscription_count() > 0, 10.0, 'the planner')
    left = [1.5, 5.5, 4.4, 1.2]
    msg = LoadGoal(goal=np.array(left), side='left', bed_height=2.5)
    msg.header.frame_id = 'base_link'
    msg.truck_pose.position.x, msg.truck_pose.position.y = 1.0, 6.0   # the goal's truck
    msg.truck_pose.orientation.w = 1.0
    res = _plan_on_goal(listener, pub, msg, 0.0, lambda r: r.success, 'a fresh left goal')
    assert res.primitive == 'load_left'
    assert list(res.goal) == pytest.approx(left)
    # An old goal is refused: stamped 10 s in the past. The answer gives the age, so the goal
    # it was judged on is known: now minus the age is this goal's stamp, not the fresh one's.

    def judged_this_old_goal(r) -> bool:
        age = re.search(r'load goal is ([0-9.]+) s old', r.message)
        return not r.success and age is not None and abs(
            listener.sim_now() - float(age.group(1)) - stamp_s(msg.header.stamp)) < 1.0
    res = _plan_on_goal(listener, pub, msg, 10.0, judged_this_old_goal, 'the goal 10 s old')
    assert 'older than goal_max_age' in res.message
    # No primitive for the right side yet.
    right = [1.5, -5.5, 4.4, 1.2]
    msg.side, msg.goal = 'right', np.array(right)
    msg.truck_pose.position.y = -6.0
    res = _plan_on_goal(listener, pub, msg, 0.0, lambda r: r.primitive == 'load_right',
                        'the right goal')
    assert not res.success and 'unknown primitive' in res.message, res.message
    assert list(res.goal) == pytest.approx(right)
    listener.node.destroy_publisher(pub)


@pytest.mark.parametrize('fields, words', [
    (dict(primitive='load_left', use_start=True, start=LOADING_START, use_goal=True,
          goal=[math.nan, 1.0, 1.0, 1.0]), 'finite'),
    (dict(primitive='load_left', use_start=True, start=LOADING_START, use_goal=True,
          goal=[25.0, 0.0, 3.0, 1.0]), 'reach'),
    (dict(primitive='no_such', use_start=True, start=LOADING_START, use_goal=True,
          goal=LOADING_GOAL), 'unknown primitive'),
])
def test_bad_plan_requests_are_refused_and_the_node_keeps_serving(graph, fields, words):
    res = _plan(graph['listener'], **fields)
    assert not res.success and words in res.message
    good = _plan(graph['listener'], primitive='load_left', use_start=True, start=LOADING_START,
                 use_goal=True, goal=LOADING_GOAL)
    assert good.success


def test_bad_bags_are_refused(graph):
    tmp = graph['tmp']
    t, joints, _ = demo_joints(kinematics=graph['kin'])
    corrupt = write_bag(str(tmp / 'corrupt'), t, joints)
    mcap = next(corrupt.glob('*.mcap'))
    mcap.write_bytes(mcap.read_bytes()[:2000])
    other = write_bag(str(tmp / 'other'), t, joints, topic='/other_states')
    for bag, words in ((tmp / 'missing', 'does not exist'), (corrupt, 'bag'),
                       (other, 'no topic /joint_states')):
        req = LearnFromBag.Request(bag_path=str(bag), name='load_right')
        res = graph['listener'].call(LearnFromBag, '/dmp_planner/learn_from_bag', req, 30.0)
        assert not res.success and words in res.message and str(bag) in res.message
    listing = graph['listener'].call(ListPrimitives, '/dmp_planner/list_primitives',
                                     ListPrimitives.Request())
    assert list(listing.names) == ['load_left']


PLANNER_MONITORS = ('joint_states rate', 'plan_load latency', 'joint states ignored',
                    'requests refused', 'internal errors')


def test_diagnostics_count_refusals_and_warn_of_ignored_input(graph):
    """/diagnostics: a refused request is counted (an answer: OK); a joint state without the
    machine's joints is ignored, and the planner warns with its names; a plan's latency is
    measured; the joint state rate is measured in sim time."""
    lst = graph['listener']

    def newest():
        arrays = node_diagnostics(lst.get('/diagnostics'), 'dmp_planner', PLANNER_MONITORS)
        return arrays[-1] if arrays else None

    lst.wait_for(lambda: newest() is not None, 60.0, "the planner's /diagnostics")
    before = int(newest()['requests refused'][2]['refused'])
    assert not _plan(lst, primitive='no_such', use_start=True, start=LOADING_START,
                     use_goal=True, goal=LOADING_GOAL).success
    assert _plan(lst, primitive='load_left', use_start=True, start=LOADING_START,
                 use_goal=True, goal=LOADING_GOAL).success
    pub = lst.node.create_publisher(JointState, '/joint_states', RELIABLE)

    def reported() -> bool:
        pub.publish(JointState(name=['left_wheel'], position=[0.0]))  # until it is reported
        d = newest()
        return d['joint states ignored'][0] == 1 and \
            int(d['requests refused'][2]['refused']) > before
    lst.wait_for(reported, 60.0, 'the ignored joint state and the refusal on /diagnostics')
    d = newest()
    print(f'\nplanner /diagnostics: {d}')
    assert 'left_wheel' in d['joint states ignored'][2]['last reason']
    assert d['requests refused'][0] == 0 and 'no_such' in d['requests refused'][2]['last reason']
    assert d['internal errors'][0] == 0
    assert 'p50 [ms]' in d['plan_load latency'][2]
    assert float(d['joint_states rate'][2]['rate [Hz]']) > 0.0


def test_execute_without_a_controller_says_so(graph):
    res = _plan(graph['listener'], primitive='load_left', use_start=True, start=LOADING_START,
                use_goal=True, goal=LOADING_GOAL, execute=True)
    assert not res.success and 'no controller' in res.message


def test_the_users_commands(graph):
    env = graph['env']
    out = subprocess.run([str(ROOT / 'scripts' / 'learn.sh'), str(graph['bag']), 'load_left'],
                         env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and 'learned load_left' in out.stdout, out.stdout + out.stderr
    answer = graph['tmp'] / 'plan.json'
    out = subprocess.run([str(ROOT / 'scripts' / 'plan_load.sh'), '--primitive', 'load_left',
                          '--goal', '1.5', '5.5', '4.4', '1.2', '--json', str(answer)],
                         env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.startswith('OK'), out.stdout + out.stderr
    data = json.loads(answer.read_text())
    assert data['success'] and len(data['positions']) == 4 * len(data['time_from_start'])
    out = subprocess.run([str(ROOT / 'scripts' / 'plan_load.sh'), '--primitive', 'load_left',
                          '--goal', '1.5', '5.5', '4.4', '1.2', '--timing', 'optimal',
                          '--json', str(answer)],
                         env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and 'optimal timing' in out.stdout, out.stdout + out.stderr
    fast = json.loads(answer.read_text())
    assert 0.0 < fast['duration_bound'] <= fast['duration'] < data['duration']
    out = subprocess.run([str(ROOT / 'scripts' / 'plan_load.sh'), '--primitive', 'nope',
                          '--goal', '1.5', '5.5', '4.4', '1.2'],
                         env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 1 and 'unknown primitive' in out.stdout
