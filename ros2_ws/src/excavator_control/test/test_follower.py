"""Tests of the follower core: plan validation and time-indexed joint references (no ROS)."""
import math

from excavator_control.follower import DIMS, FollowerConfig, parse_layout, quintic_resample
from excavator_control.follower import validate, Validation
from excavator_control.pid import FeedForward
import numpy as np
import pytest

Q0 = np.array([0.0, -0.6, 1.5, 2.2])


def minimum_jerk(t, t_end, start, goal):
    """Positions, velocities, accelerations of a minimum-jerk move (quintic) from start to goal."""
    s = np.clip(t / t_end, 0.0, 1.0)[:, None]
    d = np.asarray(goal) - np.asarray(start)
    p = start + d * (10 * s**3 - 15 * s**4 + 6 * s**5)
    v = d * (30 * s**2 - 60 * s**3 + 30 * s**4) / t_end
    a = d * (60 * s - 180 * s**2 + 120 * s**3) / t_end**2
    return p, v, a


def plan(kin, goal_offset=(-0.5, 0.3, 0.4, -0.1), t_end=4.0, n=41, q_start=Q0):
    """A plan of n points from the pose of q_start to an offset of it."""
    start = kin.fk(q_start)
    t = np.linspace(0.0, t_end, n)
    p, v, a = minimum_jerk(t, t_end, start, start + np.asarray(goal_offset))
    return t, p, v, a


def check(kin, t, p, v, a, q_now=Q0, config=None, effort=None, dims=DIMS,
          efforts=()) -> Validation:
    return validate(kin, list(dims), t, p.ravel(), v.ravel(), a.ravel(), q_now,
                    config or FollowerConfig(), effort, np.ravel(efforts))


# --- resampling ----------------------------------------------------------------------------------
def test_quintic_resampling_is_exact_for_a_quintic():
    rng = np.random.default_rng(1)
    c = rng.normal(size=(6, 2))
    poly = np.polynomial.polynomial

    def at(tt):
        return (np.stack([poly.polyval(tt, c[:, j]) for j in range(2)], 1),
                np.stack([poly.polyval(tt, poly.polyder(c[:, j])) for j in range(2)], 1),
                np.stack([poly.polyval(tt, poly.polyder(c[:, j], 2)) for j in range(2)], 1))
    knots = np.array([0.0, 0.3, 1.1, 1.7, 2.0])
    grid, p, v, a = quintic_resample(knots, *at(knots), period=0.07)
    assert grid[0] == 0.0 and grid[-1] == 2.0
    assert np.all(np.diff(grid) > 0) and np.diff(grid).max() <= 0.07 + 1e-12
    exact = at(grid)
    for got, want in zip((p, v, a), exact):
        assert got == pytest.approx(want, abs=1e-9)


def test_resampling_keeps_the_knots():
    t = np.array([0.0, 0.5, 1.0])
    p = np.array([[0.0], [1.0], [3.0]])
    v = np.array([[0.0], [2.0], [0.0]])
    a = np.zeros((3, 1))
    grid, gp, gv, _ = quintic_resample(t, p, v, a, 0.25)
    assert list(grid) == [0.0, 0.25, 0.5, 0.75, 1.0]
    assert gp[[0, 2, 4], 0] == pytest.approx([0.0, 1.0, 3.0])
    assert gv[2, 0] == pytest.approx(2.0)


# --- layout --------------------------------------------------------------------------------------
def _flat(n=3):
    return list(np.linspace(0, 1, n)), [1.0] * 4 * n, [0.0] * 4 * n, [0.0] * 4 * n


@pytest.mark.parametrize('change, words, index', [
    (lambda m: m.update(dims=['x', 'y', 'z']), "dims must be ['x', 'y', 'z', 'q']", -1),
    (lambda m: m.update(dims=['q', 'x', 'y', 'z']), 'in this order', -1),
    (lambda m: m.update(times=[0.0], positions=[1.0] * 4, velocities=[0.0] * 4,
                        accelerations=[0.0] * 4), 'at least 2 points', -1),
    (lambda m: m.update(positions=[1.0] * 11), 'positions has 11 values', -1),
    (lambda m: m.update(velocities=[]), 'velocities has 0 values', -1),
    (lambda m: m.update(accelerations=[0.0] * 13), 'need 12', -1),
    (lambda m: m['positions'].__setitem__(6, math.nan), 'point 1: positions[z] is nan', 1),
    (lambda m: m['velocities'].__setitem__(11, math.inf), 'point 2: velocities[q] is inf', 2),
    (lambda m: m['times'].__setitem__(1, math.nan), 'point 1: time_from_start', 1),
    (lambda m: m['times'].__setitem__(2, 0.5), 'point 2 at 0.5 s is not after point 1', 2),
    (lambda m: m['times'].__setitem__(0, -0.1), 'times must be >= 0', 0),
])
def test_bad_layouts_are_named(change, words, index):
    times, positions, velocities, accelerations = _flat()
    msg = {'dims': list(DIMS), 'times': times, 'positions': positions,
           'velocities': velocities, 'accelerations': accelerations}
    change(msg)
    out = parse_layout(msg['dims'], msg['times'], msg['positions'], msg['velocities'],
                       msg['accelerations'])
    assert isinstance(out, Validation) and not out.ok
    assert words in out.reason
    assert out.index == index


# --- validation ----------------------------------------------------------------------------------
def test_a_good_plan_is_accepted_and_sampled_in_time(kin):
    t, p, v, a = plan(kin)
    out = check(kin, t, p, v, a, effort=FeedForward(kin, 1600.0).torque)
    assert out.ok, out.reason
    jp = out.plan
    assert jp.start == 0.0 and jp.end == 4.0 and len(jp.t) == 401
    # At the knots the reference is the IK of the knots; the task reference is the plan.
    ik = kin.ik_trajectory(p, v, Q0)
    for i in (0, 7, 20, 33):
        ref = jp.sample(t[i] + 1e-12)
        assert ref.q == pytest.approx(ik.q[i], abs=1e-7)
        assert ref.qd == pytest.approx(ik.qd[i], abs=1e-6)
        assert ref.task == pytest.approx(p[i], abs=1e-7)
    # Between grid samples: FK of the interpolated joints stays on the plan.
    for tt in (0.123, 1.005, 2.5551, 3.999):
        ref = jp.sample(tt)
        want, wv, _ = minimum_jerk(np.array([tt]), 4.0, p[0], p[-1])
        assert kin.fk(ref.q) == pytest.approx(want[0], abs=1e-6)
        assert kin.jacobian(ref.q) @ ref.qd == pytest.approx(wv[0], abs=1e-5)
        assert ref.progress == pytest.approx(tt / 4.0)
        assert not ref.finished


def test_joint_accelerations_are_the_derivative_of_the_joint_velocities(kin):
    t, p, v, a = plan(kin, goal_offset=(-1.0, 2.0, 0.5, -0.3), t_end=5.0)
    out = check(kin, t, p, v, a)
    assert out.ok, out.reason
    jp = out.plan
    numeric = np.gradient(jp.qd, jp.t, axis=0)
    scale = np.abs(jp.qdd).max()
    assert np.abs(numeric - jp.qdd)[2:-2].max() < 0.01 * scale


def test_before_and_after_the_plan_the_reference_is_at_rest(kin):
    t, p, v, a = plan(kin)
    jp = check(kin, t + 1.0, p, v, a).plan  # the first point at t = 1 s
    before = jp.sample(0.5)
    assert before.q == pytest.approx(jp.q[0]) and not before.qd.any()
    assert before.progress == 0.0 and not before.finished
    after = jp.sample(99.0)
    assert after.finished and after.progress == 1.0
    assert after.q == pytest.approx(jp.final_q) and not after.qd.any()
    assert kin.fk(after.q) == pytest.approx(p[-1], abs=1e-7)
    assert not jp.sample(math.nan).finished


def test_the_swing_stays_continuous_with_the_arm(kin):
    """An arm that has swung a full turn plans from there, not from swing = 0."""
    q_now = Q0 + np.array([2.0 * math.pi + 0.1, 0.0, 0.0, 0.0])
    t, p, v, a = plan(kin, q_start=q_now)
    out = check(kin, t, p, v, a, q_now=q_now)
    assert out.ok, out.reason
    assert out.plan.q[0, 0] == pytest.approx(q_now[0], abs=1e-6)


def test_a_point_out_of_reach_rejects_all_of_it(kin):
    t, p, v, a = plan(kin)
    p[17, :3] = [11.0, 0.0, 3.0]
    out = check(kin, t, p, v, a)
    assert not out.ok and out.plan is None
    assert out.index == 17
    assert 'point 17' in out.reason and 'out of reach' in out.reason


def test_a_point_past_a_joint_limit_is_named(kin):
    t, p, v, a = plan(kin)
    p[25, 3] = 5.5  # a pitch only past the bucket's limits
    out = check(kin, t, p, v, a)
    assert not out.ok and out.index == 25
    assert 'point 25' in out.reason and 'bucket_joint' in out.reason and 'limit' in out.reason


def test_a_nan_rejects_it(kin):
    t, p, v, a = plan(kin)
    p[9, 1] = math.nan
    out = check(kin, t, p, v, a)
    assert not out.ok and out.index == 9
    assert 'point 9' in out.reason and 'nan' in out.reason


def test_joint_speed_over_the_model_limit_says_which_joint_and_by_how_much(kin):
    t, p, v, a = plan(kin, t_end=0.1)
    out = check(kin, t, p, v, a)
    assert not out.ok
    assert out.reason.startswith(f'point {out.index} (t = ')
    names = [n for n in kin.joint_names if f'{n} needs' in out.reason]
    assert len(names) == 1, out.reason
    j = kin.joint_names.index(names[0])
    assert f'over its limit {kin.velocity_limit[j]:.3f} rad/s' in out.reason
    # The same path, slow enough, passes; and a stricter fraction refuses it again.
    t, p, v, a = plan(kin, t_end=4.0)
    assert check(kin, t, p, v, a).ok
    strict = check(kin, t, p, v, a, config=FollowerConfig(velocity_limit_fraction=0.02))
    assert not strict.ok and 'rad/s' in strict.reason and 'over its limit' in strict.reason


def test_a_plan_must_start_where_the_arm_is(kin):
    t, p, v, a = plan(kin)
    out = check(kin, t, p + np.array([0.2, 0.0, 0.0, 0.0]), v, a)
    assert not out.ok and out.index == 0
    assert 'point 0' in out.reason and '0.200 m' in out.reason
    assert 'no joint state' in check(kin, t, p, v, a, q_now=None).reason


def test_a_violation_between_the_knots_is_found(kin):
    """Two knots in reach, but the interpolated path bulges out past the arm's reach."""
    q_far = np.array([0.0, -0.2, 0.7, 1.5])  # pivot about 8.2 m from the boom foot
    start = kin.fk(q_far)
    t = np.array([0.0, 1.0])
    p = np.stack([start, start])
    v = np.zeros((2, 4))
    a = np.tile([40.0, 0.0, 0.0, 0.0], (2, 1))  # bulges 40/32 = 1.25 m outward mid-way
    assert kin.ik_trajectory(p, v, q_far).success
    out = check(kin, t, p, v, a, q_now=q_far)
    assert not out.ok
    assert out.reason.startswith('IK between points 0 and 1 (t = ')
    assert 'out of reach' in out.reason or 'past its' in out.reason


def test_feed_forward_over_the_effort_limits_is_refused(kin):
    t, p, v, a = plan(kin, goal_offset=(0.0, 0.0, 0.5, 0.0), t_end=4.0)
    ok = check(kin, t, p, v, a, effort=FeedForward(kin, 1600.0).torque)
    assert ok.ok, ok.reason
    heavy = check(kin, t, p, v, a, effort=FeedForward(kin, 50000.0).torque)
    assert not heavy.ok
    assert 'boom_joint needs' in heavy.reason and 'kN*m' in heavy.reason


def test_a_plans_own_efforts_are_resampled_onto_the_grid_and_fed_forward(kin):
    """TaskTrajectory.efforts (a dig's soil resistance): linear in time between the points,
    none before or after the plan, trimmed to what the limits leave beside the model's
    feed-forward (a prediction: the feedback takes up the rest), named when malformed."""
    t, p, v, a = plan(kin)
    extra = np.column_stack([1e3 * t, -2e3 * t, 5e3 * np.ones_like(t), np.zeros_like(t)])
    out = check(kin, t, p, v, a, effort=FeedForward(kin, 0.0).torque, efforts=extra)
    assert out.ok, out.reason
    for tt in (0.05, 1.234, 3.9):
        ref = out.plan.sample(tt)
        assert ref.effort == pytest.approx([1e3 * tt, -2e3 * tt, 5e3, 0.0], rel=1e-9, abs=1e-9)
    assert out.plan.sample(-1.0).effort is None and out.plan.sample(5.0).effort is None
    assert check(kin, t, p, v, a).plan.sample(1.0).effort is None     # none given: none
    # Trimmed: the model's feed-forward and the plan's together stay within the limits.
    over = extra.copy()
    over[:, 1] = -2.0 * kin.effort_limit[1]
    trimmed = check(kin, t, p, v, a, effort=FeedForward(kin, 0.0).torque, efforts=over)
    assert trimmed.ok, trimmed.reason
    jp = trimmed.plan
    model = np.array([FeedForward(kin, 0.0).torque(q, qd, qdd)
                      for q, qd, qdd in zip(jp.q, jp.qd, jp.qdd)])
    total = model + jp.effort
    np.testing.assert_allclose(total[:, 1], -kin.effort_limit[1], rtol=1e-9)
    np.testing.assert_allclose(jp.effort[:, 2], 5e3, rtol=1e-9)   # within: as given
    short = check(kin, t, p, v, a, efforts=extra[:-1])
    assert not short.ok and 'efforts has 160 values' in short.reason, short.reason
    bad = extra.copy()
    bad[3, 2] = math.nan
    nan = check(kin, t, p, v, a, efforts=bad)
    assert not nan.ok and nan.index == 3 and 'efforts[2]' in nan.reason, nan.reason


def test_config_problems_are_reported():
    assert FollowerConfig().problem() is None
    assert 'sample_period' in FollowerConfig(sample_period=0.0).problem()
    assert 'velocity_limit_fraction' in FollowerConfig(velocity_limit_fraction=1.5).problem()
