"""Tests of the DMP core on a synthetic truck-loading motion (plain pytest, no ROS)."""

import math

from excavator_dmp_planner.demo import (
    loading_motion, preprocess, synthetic_loading_demo)
from excavator_dmp_planner.dmp import (
    DMP, DMPConfig, DMPState, finish, ObstacleCoupling, point_obstacle, SphereObstacle)
import numpy as np
import pytest

# 1 mm for x, y, z and 2 mrad for q: what the plan must reach at its end.
END_TOL = np.array([1e-3, 1e-3, 1e-3, 2e-3])
NEW_GOALS = [(1.5, 6.5, 4.0, 1.2), (0.0, 5.0, 5.0, 0.8), (2.0, 7.0, 3.5, 1.5),
             (0.5, 5.5, 4.8, 0.9)]
NEW_START = (5.0, 1.0, 1.5, 2.4)


@pytest.fixture(scope='module')
def clean():
    """Learn a primitive from the clean 4 s demo; return it with the preprocessed Demo."""
    t, y = synthetic_loading_demo()
    return DMP.fit([(t, y)]), preprocess(t, y)


def rk4_reference(dmp, x0, g, tau, duration, h):
    """Independent fixed-step RK4 of the paper's equations, straight from the formulas."""
    x0, g = np.asarray(x0, float), np.asarray(g, float)

    def forcing(s):
        psi = np.exp(-dmp.widths * (s - dmp.centers) ** 2)
        return dmp.weights @ psi * s / psi.sum()

    def deriv(x, v, t):
        # State (x, v) with v = tau x' as in the paper: tau v' = ..., tau x' = v.
        s = math.exp(-dmp.alpha * t / tau)
        dv = (dmp.K * (g - x) - dmp.D * v - dmp.K * (g - x0) * s + dmp.K * forcing(s)) / tau
        return v / tau, dv

    x, v = x0.copy(), np.zeros_like(x0)
    out = [x.copy()]
    for k in range(int(round(duration / h))):
        t = k * h
        a1, b1 = deriv(x, v, t)
        a2, b2 = deriv(x + 0.5 * h * a1, v + 0.5 * h * b1, t + 0.5 * h)
        a3, b3 = deriv(x + 0.5 * h * a2, v + 0.5 * h * b2, t + 0.5 * h)
        a4, b4 = deriv(x + h * a3, v + h * b3, t + h)
        x = x + h / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4)
        v = v + h / 6.0 * (b1 + 2 * b2 + 2 * b3 + b4)
        out.append(x.copy())
    return np.array(out)


def test_reproduction_matches_clean_demo(clean):
    dmp, demo = clean
    plan = dmp.plan(dmp.x0, dmp.g)
    inside = plan.t <= dmp.tau + 1e-9
    truth = loading_motion(plan.t[inside] + demo.t_start)
    rms = np.sqrt(np.mean((plan.pos[inside] - truth) ** 2, axis=0))
    assert np.all(rms <= 5e-3), rms
    assert np.all(dmp.fit_rms <= 5e-3), dmp.fit_rms


def test_fit_rms_is_the_reproduction_error_of_the_demo(clean):
    dmp, demo = clean
    plan = dmp.plan(demo.pos[0], demo.pos[-1], tau=demo.duration, dt=demo.dt)
    count = demo.t.shape[0]
    rms = np.sqrt(np.mean((plan.pos[:count] - demo.pos) ** 2, axis=0))
    np.testing.assert_allclose(dmp.fit_rms, rms, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize('goal', NEW_GOALS)
@pytest.mark.parametrize('start', ['demo', 'new'])
def test_new_goals_end_at_goal_at_rest(clean, goal, start):
    dmp, _ = clean
    x0 = dmp.x0 if start == 'demo' else np.array(NEW_START)
    plan = dmp.plan(x0, goal, pos_tol=END_TOL)
    assert plan.reached
    assert plan.t[-1] <= 3.0 * dmp.tau
    assert np.all(np.abs(plan.pos[-1] - goal) <= END_TOL)
    assert np.all(np.abs(plan.vel[-1]) <= 5e-3)
    np.testing.assert_array_equal(plan.pos[0], x0)


@pytest.mark.parametrize('goal', NEW_GOALS)
@pytest.mark.parametrize('start', ['demo', 'new'])
def test_overshoot_is_bounded_and_as_defined(clean, goal, start):
    dmp, _ = clean
    x0 = dmp.x0 if start == 'demo' else np.array(NEW_START)
    goal = np.array(goal)
    plan = dmp.plan(x0, goal)
    direction = np.sign(goal - x0)
    expected = np.maximum(np.max(direction * (plan.pos - goal), axis=0), 0.0)
    np.testing.assert_allclose(plan.overshoot, expected)
    # Stated bound: 5 % of the distance to travel plus 1 cm (1e-2 rad for q).
    assert np.all(plan.overshoot <= 0.05 * np.abs(goal - x0) + 1e-2), plan.overshoot


def test_reproduction_barely_overshoots(clean):
    dmp, _ = clean
    assert np.all(dmp.plan(dmp.x0, dmp.g).overshoot <= 5e-3)


@pytest.mark.parametrize('goal', [None, NEW_GOALS[1]])
def test_doubling_tau_gives_same_path_at_half_speed(clean, goal):
    dmp, _ = clean
    goal = dmp.g if goal is None else goal
    fast = dmp.plan(dmp.x0, goal, tau=dmp.tau)
    slow = dmp.plan(dmp.x0, goal, tau=2.0 * dmp.tau)
    count = min(fast.t.shape[0], (slow.t.shape[0] + 1) // 2)
    np.testing.assert_allclose(slow.t[:2 * count:2], 2.0 * fast.t[:count])
    np.testing.assert_allclose(slow.pos[:2 * count:2], fast.pos[:count], atol=1e-4)
    np.testing.assert_allclose(slow.vel[:2 * count:2], 0.5 * fast.vel[:count], atol=5e-4)
    assert slow.reached and fast.reached
    assert slow.t[-1] > 1.5 * fast.t[-1]


def test_goal_switch_during_execution(clean):
    dmp, _ = clean
    first, second = np.array(NEW_GOALS[0]), np.array(NEW_GOALS[2])
    dt = 0.01
    state = dmp.start(dmp.x0)
    positions, velocities = [state.x], [state.v]
    for k in range(int(3.0 * dmp.tau / dt)):
        goal = first if state.t < 0.5 * dmp.tau else second
        state = dmp.step(state, goal, dt)
        positions.append(state.x)
        velocities.append(state.v)
        if (state.t >= dmp.tau and np.all(np.abs(state.x - second) <= END_TOL)
                and np.all(np.abs(state.v) <= 5e-3)):
            break
    pos, vel = np.array(positions), np.array(velocities)
    assert np.all(np.abs(pos[-1] - second) <= END_TOL)
    assert np.all(np.abs(vel[-1]) <= 5e-3)
    # Continuity: no sample-to-sample jump beyond what the velocity explains.
    steps = np.linalg.norm(np.diff(pos[:, :3], axis=0), axis=1)
    speeds = np.linalg.norm(vel[:, :3], axis=1)
    assert np.all(steps <= 1.1 * dt * np.maximum(speeds[:-1], speeds[1:]) + 1e-6)
    # The velocity changes smoothly across the switch (a goal jump changes x'' only).
    switch = int(round(0.5 * dmp.tau / dt))
    jump = np.abs(vel[switch + 1] - vel[switch])
    assert np.all(jump <= 0.2), jump
    assert state.t < 3.0 * dmp.tau


def test_rollout_with_moving_goal_matches_step_loop(clean):
    dmp, _ = clean
    goals = np.array(NEW_GOALS[:2])

    def goal_fn(t):
        return goals[0] if t < 2.0 else goals[1]

    plan = dmp.rollout(dmp.x0, goal_fn)
    assert plan.reached
    np.testing.assert_array_equal(plan.g, goals[1])
    assert np.all(np.abs(plan.pos[-1] - goals[1]) <= END_TOL)


def test_stepper_matches_vectorised_plan(clean):
    dmp, _ = clean
    vectorised = dmp.plan(dmp.x0, NEW_GOALS[0])
    stepped = dmp.rollout(dmp.x0, lambda _t: NEW_GOALS[0])
    count = min(vectorised.t.shape[0], stepped.t.shape[0])
    # At dt = 10 ms the first-order hold of the vectorised plan differs by ~3e-5 m.
    np.testing.assert_allclose(stepped.pos[:count], vectorised.pos[:count], atol=1e-4)
    np.testing.assert_allclose(stepped.acc[:count], vectorised.acc[:count], atol=5e-3)


@pytest.mark.parametrize('config', [DMPConfig(), DMPConfig(D=12.0), DMPConfig(D=30.0),
                                    DMPConfig(K=1000.0)],
                         ids=['critical', 'underdamped', 'overdamped', 'stiff_multiblock'])
def test_vectorised_plan_matches_rk4_reference(config):
    t, y = synthetic_loading_demo()
    dmp = DMP.fit([(t, y)], config=config)
    goal = np.array(NEW_GOALS[0])
    duration = 1.5 * dmp.tau
    plan = dmp.plan(dmp.x0, goal, dt=0.002, pos_tol=1e-12, vel_tol=1e-12,
                    max_duration=duration)
    reference = rk4_reference(dmp, dmp.x0, goal, dmp.tau, duration, 0.001)[::2]
    assert not plan.reached and plan.pos.shape == reference.shape
    np.testing.assert_allclose(plan.pos, reference, atol=1e-5)


def test_long_horizon_is_stable(clean):
    dmp, _ = clean
    plan = dmp.plan(dmp.x0, NEW_GOALS[1], pos_tol=1e-12, vel_tol=1e-12)
    assert not plan.reached
    assert plan.t.shape[0] == int(round(3.0 * dmp.tau / 0.01)) + 1
    assert np.all(np.isfinite(plan.pos)) and np.all(np.isfinite(plan.acc))
    assert np.all(np.abs(plan.pos[-1] - NEW_GOALS[1]) <= 1e-3)
    long = dmp.plan(dmp.x0, NEW_GOALS[1], pos_tol=1e-12, vel_tol=1e-12,
                    max_duration=20.0 * dmp.tau)
    assert np.all(np.abs(long.pos[-1] - NEW_GOALS[1]) <= 1e-9)
    assert np.all(np.abs(long.vel[-1]) <= 1e-9)


def test_plan_samples_and_acceleration_are_consistent(clean):
    dmp, _ = clean
    plan = dmp.plan(dmp.x0, NEW_GOALS[0], dt=0.005)
    np.testing.assert_allclose(np.diff(plan.t), 0.005)
    # Central differences of the exact states approximate the returned derivatives.
    np.testing.assert_allclose((plan.pos[2:] - plan.pos[:-2]) / 0.01, plan.vel[1:-1],
                               atol=2e-3)
    np.testing.assert_allclose((plan.vel[2:] - plan.vel[:-2]) / 0.01, plan.acc[1:-1],
                               atol=2e-2)


@pytest.fixture(scope='module')
def obstacle_case(clean):
    dmp, _ = clean
    nominal = dmp.plan(dmp.x0, dmp.g)
    centre = nominal.pos[int(0.45 * dmp.tau / 0.01), :3]
    return dmp, nominal, SphereObstacle(centre, 0.5)


def test_obstacle_on_path_is_violated_without_coupling(obstacle_case):
    _, nominal, sphere = obstacle_case
    assert sphere.distance(nominal.pos[:, :3]).min() < -0.4


def test_obstacle_coupling_keeps_clearance_and_reaches_goal(obstacle_case):
    dmp, nominal, sphere = obstacle_case
    plan = dmp.plan(dmp.x0, dmp.g, obstacles=[sphere])
    # Stated clearance: at least 0.1 m outside the surface.
    assert sphere.distance(plan.pos[:, :3]).min() >= 0.1
    assert plan.reached
    assert np.all(np.abs(plan.pos[-1] - dmp.g) <= END_TOL)
    # Only x, y, z are coupled: q follows the unperturbed plan.
    count = min(plan.t.shape[0], nominal.t.shape[0])
    np.testing.assert_allclose(plan.pos[:count, 3], nominal.pos[:count, 3], atol=1e-4)


def test_point_obstacle_is_avoided(obstacle_case):
    dmp, nominal, sphere = obstacle_case
    point = point_obstacle(sphere.center)
    plan = dmp.plan(dmp.x0, dmp.g, obstacles=[point], coupling=ObstacleCoupling(lam=10.0))
    assert point.distance(plan.pos[:, :3]).min() >= 0.3
    assert plan.reached


def test_several_demos_learn_one_primitive():
    specs = [
        {'noise_std': 0.002, 'seed': 0},
        {'start': (6.05, 0.05, 2.0, 2.6), 'goal': (1.1, 6.05, 4.45, 1.05), 'duration': 3.6,
         'noise_std': 0.002, 'seed': 1},
        {'start': (5.95, -0.05, 2.05, 2.55), 'goal': (0.9, 5.95, 4.55, 0.95), 'duration': 4.4,
         'noise_std': 0.002, 'seed': 2, 'idle_before': 0.5, 'idle_after': 0.7,
         'jitter_s': 0.002}]
    demos = [preprocess(*synthetic_loading_demo(**spec)) for spec in specs]
    pooled = DMP.fit(demos)
    assert pooled.tau == pytest.approx(np.mean([d.duration for d in demos]))
    assert len(pooled.demo_x0s) == 3 and len(pooled.demo_gs) == 3
    np.testing.assert_array_equal(pooled.demo_gs[2], demos[2].pos[-1])
    assert pooled.n_samples == sum(d.t.shape[0] for d in demos)
    pooled_err, other_err = [], []
    for i, demo in enumerate(demos):
        plan = pooled.plan(demo.pos[0], demo.pos[-1], tau=demo.duration, dt=demo.dt)
        count = demo.t.shape[0]
        rms = np.sqrt(np.mean((plan.pos[:count] - demo.pos) ** 2, axis=0))
        np.testing.assert_allclose(pooled.fit_rms_demos[i], rms, rtol=1e-9)
        # Stated bound: 25 mm (x, y, z) and 25 mrad (q) RMS for every demo.
        assert np.all(rms <= 0.025), (i, rms)
        assert plan.reached
        other = DMP.fit([demos[(i + 1) % 3]])
        plan_other = other.plan(demo.pos[0], demo.pos[-1], tau=demo.duration, dt=demo.dt)
        rms_other = np.sqrt(np.mean((plan_other.pos[:count] - demo.pos) ** 2, axis=0))
        pooled_err.append(rms.max())
        other_err.append(rms_other.max())
    # Pooling uses every demo: it beats a primitive learned from one other demo.
    assert np.mean(pooled_err) < np.mean(other_err)


def test_several_demos_must_have_matching_dims():
    t, y = synthetic_loading_demo()
    with pytest.raises(ValueError, match='shape'):
        DMP.fit([(t, y), (t, y[:, :3])])


def test_dims_are_general():
    t, y = synthetic_loading_demo()
    dmp = DMP.fit([(t, y[:, :2])], dims=('x', 'y'))
    plan = dmp.plan(dmp.x0, (1.2, 6.3))
    assert plan.pos.shape[1] == 2 and plan.reached
    with pytest.raises(ValueError, match='x, y, z'):
        dmp.plan(dmp.x0, dmp.g, obstacles=[point_obstacle((3.0, 3.0, 3.0))])


@pytest.mark.parametrize('kwargs, message', [
    ({'g': (1.0, np.nan, 4.5, 1.0)}, 'NaN or inf in dimension'),
    ({'g': (1.0, 6.0, 4.5)}, r'shape \(4,\)'),
    ({'x0': [[6.0, 0.0, 2.0, 2.6]]}, r'shape \(4,\)'),
    ({'x0': (np.inf, 0.0, 2.0, 2.6)}, 'NaN or inf'),
    ({'tau': -1.0}, 'tau must be a finite number > 0'),
    ({'tau': np.nan}, 'tau must be a finite number > 0'),
    ({'dt': 0.0}, 'dt must be a finite number > 0'),
    ({'dt': 1.0}, 'dt must be at most tau / 10'),
    ({'pos_tol': -1e-3}, 'pos_tol must be > 0'),
    ({'max_duration': 1.0}, 'max_duration must be >= tau'),
    ({'earliest': 0.0}, 'earliest must be within'),
    ({'earliest': np.nan}, 'earliest must be within'),
    ({'obstacles': [(1.0, 2.0, 3.0)]}, 'SphereObstacle'),
])
def test_bad_plan_input_raises_clear_error(clean, kwargs, message):
    dmp, _ = clean
    args = {'x0': dmp.x0, 'g': dmp.g}
    args.update(kwargs)
    with pytest.raises(ValueError, match=message):
        dmp.plan(**args)


@pytest.mark.parametrize('kwargs, message', [
    ({'K': np.nan}, 'K must be a finite number > 0'),
    ({'K': -5.0}, 'K must be a finite number > 0'),
    ({'D': 0.0}, 'D must be a finite number > 0'),
    ({'alpha': float('inf')}, 'alpha must be a finite number > 0'),
    ({'n_basis': 1}, 'n_basis must be an integer >= 2'),
    ({'n_basis': 2.5}, 'n_basis must be an integer >= 2'),
    ({'rest_padding': -0.1}, 'rest_padding must be'),
])
def test_bad_config_raises_clear_error(kwargs, message):
    with pytest.raises(ValueError, match=message):
        DMPConfig(**kwargs)


def test_bad_step_and_obstacle_input(clean):
    dmp, _ = clean
    state = dmp.start(dmp.x0)
    with pytest.raises(ValueError, match='NaN or inf'):
        dmp.step(state, (1.0, 6.0, np.nan, 1.0), 0.01)
    with pytest.raises(ValueError, match='dt must be'):
        dmp.step(state, dmp.g, -0.01)
    with pytest.raises(ValueError, match='DMPState'):
        dmp.step((dmp.x0, np.zeros(4)), dmp.g, 0.01)
    with pytest.raises(ValueError, match='phase'):
        dmp.step(DMPState(dmp.x0, np.zeros(4), 2.0, 0.0, dmp.x0), dmp.g, 0.01)
    with pytest.raises(ValueError, match='radius'):
        SphereObstacle((1.0, 2.0, 3.0), -1.0)
    with pytest.raises(ValueError, match=r'shape \(3,\)'):
        SphereObstacle((1.0, 2.0), 1.0)


def test_bad_demos_raise_clear_error():
    with pytest.raises(ValueError, match='empty'):
        DMP.fit([])
    t, y = synthetic_loading_demo()
    with pytest.raises(ValueError, match='Demo or a'):
        DMP.fit([42])


def test_finish_ends_a_loose_plan_at_the_goal_at_rest_smoothly(clean):
    """The DMP until within 3 cm and slow, then the quintic blend: exactly at the goal, at
    rest, with position, velocity and acceleration continuous where the blend starts."""
    dmp, demo = clean
    goal = np.array([1.2, 5.5, 4.4, 0.9])
    loose = dmp.plan(demo.pos[0], goal, pos_tol=0.03, vel_tol=0.05, earliest=0.7)
    tight = dmp.plan(demo.pos[0], goal)
    assert loose.reached and loose.t[-1] < tight.t[-1]
    done = finish(loose, 0.4)
    k = len(loose.t)
    assert done.t[-1] == pytest.approx(loose.t[-1] + 0.4)
    np.testing.assert_allclose(done.pos[-1], goal, atol=1e-12)
    np.testing.assert_allclose(done.vel[-1], 0.0, atol=1e-12)
    np.testing.assert_allclose(done.acc[-1], 0.0, atol=1e-9)
    np.testing.assert_array_equal(done.pos[:k], loose.pos)
    dt = loose.t[1] - loose.t[0]
    # Across the junction the steps are what the velocity and acceleration say.
    np.testing.assert_allclose(done.pos[k] - done.pos[k - 1], done.vel[k - 1] * dt +
                               0.5 * done.acc[k - 1] * dt * dt, atol=2e-5)
    assert np.abs(done.acc[k] - done.acc[k - 1]).max() < 0.2
    # The blend does not overshoot the way the plan was going by more than the gap it closes.
    gap = np.abs(goal - loose.pos[-1])
    assert np.all(np.abs(done.pos[k:] - goal) <= gap + 0.02)
    with pytest.raises(ValueError, match='duration'):
        finish(loose, 0.0)
