"""Tests of the planner's logic (no ROS): learning from bags, plan_load's choices and refusals."""
import math
from pathlib import Path

from excavator_dmp_planner.demo import LOADING_GOAL, LOADING_START
from excavator_dmp_planner.demo_bag import DemoBagError, read_demo
from excavator_dmp_planner.planner import LoadGoalState, Planner
from excavator_dmp_planner.synthetic_bag import demo_joints, write_bag
import numpy as np
import pytest


@pytest.fixture(scope='module')
def demo_bag(tmp_path_factory, kin):
    t, joints, _ = demo_joints(kinematics=kin)
    return write_bag(str(tmp_path_factory.mktemp('bags') / 'demo_left'), t, joints)


@pytest.fixture()
def planner(tmp_path, kin, demo_bag):
    p = Planner(str(tmp_path / 'library'), kinematics=kin)
    result = p.learn(str(demo_bag), 'load_left')
    assert result.success, result.message
    return p


def test_read_demo_gives_the_task_space_path(demo_bag, kin):
    demo = read_demo(str(demo_bag), kinematics=kin)
    assert demo.joints.shape == demo.task.shape == (len(demo.t), 4)
    assert np.all(np.diff(demo.t) > 0)
    assert np.allclose(demo.task[0], LOADING_START, atol=0.01)
    assert np.allclose(demo.task[-1], LOADING_GOAL, atol=0.01)


def test_sqlite3_bags_are_read_too(tmp_path, kin):
    t, joints, _ = demo_joints(kinematics=kin)
    bag = write_bag(str(tmp_path / 'sqlite'), t, joints, storage='sqlite3')
    assert len(read_demo(str(bag), kinematics=kin).t) == len(t)


def test_learning_reports_fit_and_samples(planner, demo_bag):
    result = planner.learn(str(demo_bag), 'load_left')
    assert result.success
    assert result.samples == len(read_demo(str(demo_bag)).t)
    assert 0.0 < result.fit_rms < 0.005
    assert planner.names() == ['load_left']
    entry = planner.entries()[0]
    assert str(Path(demo_bag).resolve()) in entry.info['sources']


def test_plan_reproduces_the_demo_between_its_start_and_goal(planner, demo_bag, kin):
    demo = read_demo(str(demo_bag), kinematics=kin)
    result = planner.plan('load_left', start=LOADING_START, goal=LOADING_GOAL)
    assert result.success, result.message
    plan = result.plan
    assert np.linalg.norm(plan.pos[-1, :3] - np.asarray(LOADING_GOAL[:3])) <= 1e-3
    assert abs(plan.pos[-1, 3] - LOADING_GOAL[3]) <= 2e-3
    # Every planned point lies near the demonstrated path (shape kept).
    d = np.linalg.norm(plan.pos[:, None, :3] - demo.task[None, :, :3], axis=2).min(axis=1)
    assert d.max() < 0.02


def test_plan_from_the_current_joints_and_the_perceived_goal(planner, kin):
    joints = kin.ik(np.array([6.5, 0.5, 2.5, 2.8]), kin.nominal).q
    goal = LoadGoalState(np.array([1.5, 5.5, 4.4, 1.2]), 'left', stamp=10.0)
    result = planner.plan('', joints=joints, load_goal=goal, now=10.5)
    assert result.success, result.message
    assert result.primitive == 'load_left'
    assert np.allclose(result.plan.pos[0], kin.fk(joints))
    assert np.linalg.norm(result.plan.pos[-1, :3] - goal.goal[:3]) <= 1e-3


def test_plans_respect_the_joint_speed_limits(planner, kin):
    planner.config.tau_scale = 0.3  # asks for a 3x faster motion than the demo
    result = planner.plan('load_left', start=LOADING_START, goal=LOADING_GOAL)
    assert result.success, result.message
    assert 'slowed down' in result.message
    ik = kin.ik_trajectory(result.plan.pos, result.plan.vel, kin.nominal)
    assert np.all(np.abs(ik.qd) <= kin.velocity_limit * planner.config.speed_margin + 1e-9)


def test_time_scale_speeds_a_plan_up_within_the_limits(planner):
    base = planner.plan('load_left', start=LOADING_START, goal=LOADING_GOAL)
    quick = planner.plan('load_left', start=LOADING_START, goal=LOADING_GOAL, time_scale=0.8)
    assert base.success and quick.success, (base.message, quick.message)
    assert quick.plan.t[-1] < base.plan.t[-1]
    # Asked far too fast, it is slowed down to the limits, and says so; an empty bucket needs
    # less effort, so it may go at least as fast as a full one.
    full = planner.plan('load_left', start=LOADING_START, goal=LOADING_GOAL, time_scale=0.3)
    empty = planner.plan('load_left', start=LOADING_START, goal=LOADING_GOAL, time_scale=0.3,
                         payload_kg=0.0)
    assert full.success and 'slowed down' in full.message
    assert empty.success and empty.plan.t[-1] <= full.plan.t[-1] + 1e-9


def test_a_sharp_finish_is_checked_point_by_point(planner, kin):
    """The finishing blend is short: every one of its points is checked against the efforts."""
    planner.config.finish_time = 0.05  # a sharp one: checked every 10th point only, its
    planner.config.pos_tol = planner.config.q_tol = 0.05  # efforts would reach 2.9x the limits
    planner.config.vel_tol = 0.2
    result = planner.plan('load_left', start=LOADING_START, goal=[1.3, 5.6, 4.4, 1.0],
                          time_scale=0.8)
    assert result.success, result.message
    plan = result.plan
    ik = kin.ik_trajectory(plan.pos, plan.vel, kin.nominal)
    qdd = np.gradient(ik.qd, plan.t, axis=0)
    tail = range(len(plan.t) - 12, len(plan.t))
    worst = max(float(np.max(np.abs(kin.inverse_dynamics(
        ik.q[i], ik.qd[i], qdd[i], payload_kg=planner.config.payload_kg, include_damping=True))
        / kin.effort_limit)) for i in tail)
    assert worst <= planner.config.effort_margin + 1e-9


@pytest.mark.parametrize('kwargs, words', [
    (dict(primitive='load_left', start=LOADING_START, goal=LOADING_GOAL, time_scale=0.1),
     'time_scale must be'),
    (dict(primitive='load_left', start=LOADING_START, goal=LOADING_GOAL,
          time_scale=math.nan), 'time_scale must be'),
    (dict(primitive='load_left', start=LOADING_START, goal=LOADING_GOAL, payload_kg=-1.0),
     'payload_kg must be'),
    (dict(primitive='load_nowhere', start=LOADING_START, goal=LOADING_GOAL), 'unknown primitive'),
    (dict(primitive='load_left', start=LOADING_START, goal=[math.nan, 0, 0, 0]), 'finite'),
    (dict(primitive='load_left', start=[math.inf, 0, 0, 0], goal=LOADING_GOAL), 'finite'),
    (dict(primitive='load_left', start=LOADING_START, goal=[30.0, 0.0, 2.0, 1.0]), 'reach'),
    (dict(primitive='load_left', goal=LOADING_GOAL), 'no joint state'),
    (dict(primitive='load_left', start=LOADING_START), 'no load goal'),
    (dict(start=LOADING_START, goal=LOADING_GOAL), 'no primitive named'),
])
def test_bad_requests_are_refused_with_a_reason(planner, kwargs, words):
    result = planner.plan(**kwargs)
    assert not result.success
    assert words in result.message


def test_a_stale_load_goal_is_refused(planner):
    goal = LoadGoalState(np.array([1.5, 5.5, 4.4, 1.2]), 'left', stamp=10.0)
    result = planner.plan('', start=LOADING_START, load_goal=goal, now=10.0 + 5.0)
    assert not result.success and 'old' in result.message


def test_a_load_goal_from_before_a_reset_is_refused(planner):
    goal = LoadGoalState(np.array([1.5, 5.5, 4.4, 1.2]), 'left', stamp=30.0)
    result = planner.plan('', start=LOADING_START, load_goal=goal, now=2.0)
    assert not result.success and 'future' in result.message


def test_an_empty_library_is_refused(tmp_path):
    result = Planner(str(tmp_path / 'none')).plan('load_left', LOADING_START, LOADING_GOAL)
    assert not result.success and 'empty' in result.message


def _bad_bags(tmp_path, kin):
    missing = tmp_path / 'missing'
    empty = tmp_path / 'empty'
    empty.mkdir()
    t, joints, _ = demo_joints(kinematics=kin)
    no_meta = write_bag(str(tmp_path / 'no_meta'), t, joints)
    (no_meta / 'metadata.yaml').unlink()
    truncated = write_bag(str(tmp_path / 'truncated'), t, joints)
    mcap = next(truncated.glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) // 3])
    other = write_bag(str(tmp_path / 'other_topic'), t, joints, topic='/other')
    few = write_bag(str(tmp_path / 'few'), t[:5], joints[:5])
    return [(missing, 'does not exist'), (empty, 'metadata.yaml'), (no_meta, 'metadata.yaml'),
            (truncated, 'bag'), (other, 'no topic /joint_states'), (few, 'only 5')]


def test_bad_bags_are_refused_naming_the_bag(tmp_path, kin, planner):
    for bag, words in _bad_bags(tmp_path, kin):
        with pytest.raises(DemoBagError, match=words) as info:
            read_demo(str(bag), kinematics=kin)
        assert str(bag) in str(info.value)
        result = planner.learn(str(bag), 'load_right')
        assert not result.success and str(bag) in result.message
    assert planner.names() == ['load_left']  # nothing was lost or half-written


def test_bad_names_are_refused(planner, demo_bag):
    for name in ('', '../evil', 'a/b', '1abc'):
        result = planner.learn(str(demo_bag), name)
        assert not result.success and 'name' in result.message


def test_a_reversed_demonstration_learns_the_way_back(planner, demo_bag):
    result = planner.learn(str(demo_bag), 'return_left', reverse=True)
    assert result.success and 'backwards' in result.message
    back = planner.plan('return_left', start=LOADING_GOAL, goal=LOADING_START)
    assert back.success, back.message
    forward = planner.plan('load_left', start=LOADING_START, goal=LOADING_GOAL)
    # The way back retraces the way there: every point lies near the forward path.
    d = np.linalg.norm(back.plan.pos[:, None, :3] - forward.plan.pos[None, :, :3], axis=2)
    assert d.min(axis=1).max() < 0.03


# --- the time-optimal timing ---------------------------------------------------------------------
def _efforts_along(kin, plan, payload_kg):
    """|tau| / limit and |qd| / limit at every sample, as control derives them from the plan."""
    ik = kin.ik_trajectory(plan.pos, plan.vel, kin.nominal)
    assert ik.success, ik.reason
    qdd = kin.joint_accelerations(ik.q, ik.qd, plan.acc)
    tau = kin.inverse_dynamics_batch(ik.q, ik.qd, qdd, payload_kg, include_damping=True)
    return np.abs(tau) / kin.effort_limit, np.abs(ik.qd) / kin.velocity_limit


@pytest.mark.parametrize('goal', [LOADING_GOAL, (1.8, 5.2, 4.6, 1.3), (0.6, 6.3, 4.2, 1.1)])
def test_the_optimal_timing_is_faster_within_the_limits_and_near_its_bound(planner, kin, goal):
    demo = planner.plan('load_left', start=LOADING_START, goal=goal)
    fast = planner.plan('load_left', start=LOADING_START, goal=goal, timing='optimal')
    assert demo.success and fast.success, (demo.message, fast.message)
    assert fast.timing == 'optimal' and demo.timing == 'demonstration'
    assert fast.duration == pytest.approx(fast.plan.t[-1])
    # The bound is the least time of the same path: both plans are above it; the optimal one
    # close to it (the margins kept for the feedback), the demonstration's far from it.
    assert fast.duration_bound <= fast.duration <= 1.15 * fast.duration_bound
    assert demo.duration_bound <= demo.duration
    assert fast.duration < 0.9 * demo.duration
    assert f'{fast.time_over_bound:.3f}x' in fast.message
    # Every sample within the limits as control checks them (the full limits; the planner
    # keeps its margins at its grid, the samples between may use a little of them).
    effort, speed = _efforts_along(kin, fast.plan, planner.config.payload_kg)
    assert effort.max() <= 1.0 and speed.max() <= 1.0
    # From rest to rest at the goal.
    assert np.allclose(fast.plan.vel[[0, -1]], 0.0, atol=1e-9)
    assert np.allclose(fast.plan.pos[-1], goal, atol=1e-6)


def test_the_optimal_timing_keeps_the_path(planner):
    demo = planner.plan('load_left', start=LOADING_START, goal=LOADING_GOAL)
    fast = planner.plan('load_left', start=LOADING_START, goal=LOADING_GOAL, timing='optimal')
    # Each point of the fast plan lies on the demonstration-timed plan's path (x, y, z and q),
    # up to the two paths' sampling (the demonstration's plan has its shorter finishing blend,
    # so its last 0.6 s of path are left out of the comparison).
    keep = fast.plan.t < fast.plan.t[-1] - 0.6
    pts = fast.plan.pos[keep][:, None, :]
    a, b = demo.plan.pos[None, :-1], demo.plan.pos[None, 1:]   # the path's segments
    f = np.clip(np.sum((pts - a) * (b - a), axis=2)
                / np.maximum(np.sum((b - a) ** 2, axis=2), 1e-300), 0.0, 1.0)
    d = np.min(np.linalg.norm(pts - (a + f[:, :, None] * (b - a)), axis=2), axis=1)
    assert d.max() < 0.002


def test_an_empty_bucket_is_timed_faster_than_a_full_one(planner):
    full = planner.plan('load_left', start=LOADING_START, goal=LOADING_GOAL, timing='optimal')
    empty = planner.plan('load_left', start=LOADING_START, goal=LOADING_GOAL, timing='optimal',
                         payload_kg=0.0)
    assert empty.success and empty.duration < full.duration


def test_the_optimal_timing_slowed_down_and_its_refusals(planner):
    fast = planner.plan('load_left', start=LOADING_START, goal=LOADING_GOAL, timing='optimal')
    slow = planner.plan('load_left', start=LOADING_START, goal=LOADING_GOAL, timing='optimal',
                        time_scale=2.0)
    assert slow.success and slow.duration == pytest.approx(2.0 * fast.duration, rel=1e-6)
    assert 'slowed down 2x' in slow.message
    faster = planner.plan('load_left', start=LOADING_START, goal=LOADING_GOAL, timing='optimal',
                          time_scale=0.5)
    assert not faster.success and 'within [1, 5]' in faster.message
    bad = planner.plan('load_left', start=LOADING_START, goal=LOADING_GOAL, timing='fastest')
    assert not bad.success and 'demonstration, optimal' in bad.message
    # A bucket too heavy to hold: refused, saying which limit.
    heavy = planner.plan('load_left', start=LOADING_START, goal=LOADING_GOAL, timing='optimal',
                         payload_kg=60000.0)
    assert not heavy.success and 'effort limit is exceeded at rest' in heavy.message
