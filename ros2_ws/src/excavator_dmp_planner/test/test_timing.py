"""The time-optimal timing core (timing.py): against closed-form timings, and its own pieces."""
import math

from excavator_dmp_planner import timing
from excavator_dmp_planner.timing import joint_constraints, Limits, parameterize, \
    parameterize_each, smooth
import numpy as np
import pytest


def straight(n: int = 100, length: float = 4.0):
    """One joint along q = s, s in [0, length]: q_s = 1, q_ss = 0."""
    s = np.linspace(0.0, length, n + 1)
    return s, np.ones((n + 1, 1)), np.zeros((n + 1, 1))


def trapezoid(length: float, v: float, a: float, d: float) -> float:
    """Rest to rest over length, speed v, acceleration a, deceleration d: the least time."""
    peak = math.sqrt(2.0 * length / (1.0 / a + 1.0 / d))
    if peak <= v:
        return peak / a + peak / d
    return v / a + v / d + (length - v * v / (2 * a) - v * v / (2 * d)) / v


@pytest.mark.parametrize('v, a', [(1.0, 0.5), (10.0, 0.5), (0.5, 2.0)])
def test_speed_and_acceleration_limits_give_the_trapezoid(v, a):
    s, qs, qss = straight()
    result = parameterize(joint_constraints(s, qs, qss, [v], [a]))
    assert result.success, result.message
    assert result.duration == pytest.approx(trapezoid(4.0, v, a, a), rel=2e-3)
    # Rest to rest, and the speed within its limit everywhere on the grid.
    assert result.x[0] == 0.0 and result.x[-1] == 0.0
    assert np.all(np.sqrt(result.x) <= v * (1 + 1e-9))


def test_an_effort_limit_with_gravity_accelerates_slower_than_it_brakes():
    # tau = I qdd + c, |tau| <= 1000: up to (1000 - 500) / I forward, (1000 + 500) / I braking.
    s, qs, qss = straight()
    inertia, c = 2000.0, 500.0
    rows = joint_constraints(s, qs, qss, [math.inf], [math.inf],
                             effort=(inertia * qs, 0.0 * qs, c + 0.0 * qs), effort_limit=[1000.0])
    result = parameterize(rows)
    assert result.success, result.message
    assert result.duration == pytest.approx(trapezoid(4.0, math.inf, 0.25, 0.75), rel=2e-3)


def test_margins_scale_the_limits_and_the_damping_reserve_comes_off_first():
    s, qs, qss = straight()
    free = parameterize(joint_constraints(s, qs, qss, [1.0], [math.inf],
                                          effort=(1000.0 * qs, 0 * qs, 0 * qs),
                                          effort_limit=[500.0]))
    tight = parameterize(joint_constraints(s, qs, qss, [1.0], [math.inf],
                                           effort=(1000.0 * qs, 0 * qs, 0 * qs),
                                           effort_limit=[500.0], speed_margin=0.5,
                                           effort_margin=0.8, effort_reserve=[100.0]))
    assert free.duration == pytest.approx(trapezoid(4.0, 1.0, 0.5, 0.5), rel=2e-3)
    # speed 0.5, acceleration (0.8 * 500 - 100) / 1000 = 0.3.
    assert tight.duration == pytest.approx(trapezoid(4.0, 0.5, 0.3, 0.3), rel=2e-3)


def test_every_limit_holds_at_both_ends_of_every_segment():
    # A curved two-joint path with a varying inertia and gravity.
    n = 80
    s = np.linspace(0.0, 3.0, n + 1)
    q = np.stack((np.sin(s), 0.3 * s ** 2), axis=1)
    qs = np.stack((np.cos(s), 0.6 * s), axis=1)
    qss = np.stack((-np.sin(s), 0.6 + 0 * s), axis=1)
    M = 1000.0 * (1.5 + np.cos(q[:, 1]))[:, None]
    effort = (M * qs, M * qss, 300.0 * np.cos(q))
    limit = np.array([900.0, 700.0])
    rows = joint_constraints(s, qs, qss, [1.2, 0.8], [2.0, 1.5], effort, limit)
    result = parameterize(rows)
    assert result.success, result.message
    x, u = result.x, result.u
    for i in range(n):
        for at, xi in ((i, x[i]), (i + 1, x[i + 1])):
            qdd = qs[at] * u[i] + qss[at] * xi
            tau = effort[0][at] * u[i] + effort[1][at] * xi + effort[2][at]
            assert np.all(np.abs(qdd) <= np.array([2.0, 1.5]) * (1 + 1e-6) + 1e-9)
            assert np.all(np.abs(tau) <= limit * (1 + 1e-6))
            assert np.all(np.abs(qs[at]) * math.sqrt(xi) <= np.array([1.2, 0.8]) + 1e-9)


def test_inner_points_are_held_too():
    s, qs, qss = straight(20)
    rows = joint_constraints(s, qs, qss, [10.0], [1.0])
    mid = joint_constraints(0.5 * (s[1:] + s[:-1]), qs[1:], qss[1:], [0.3], [1.0])
    both = parameterize(rows, mid)
    assert both.success
    # The inner points' speed limit 0.3 binds; at the grid points it does not, alone.
    assert parameterize(rows).duration < both.duration
    x_mid = 0.5 * (both.x[1:] + both.x[:-1])
    assert np.all(np.sqrt(x_mid) <= 0.3 * (1 + 1e-9))


def test_a_path_that_cannot_be_held_at_rest_is_refused_with_the_row_named():
    s, qs, qss = straight(10)
    rows = joint_constraints(s, qs, qss, [1.0], [math.inf], (qs, 0 * qs, 2000.0 + 0 * qs),
                             [1000.0], joint_names=['boom_joint'])
    result = parameterize(rows)
    assert not result.success and math.isnan(result.duration)
    assert 'boom_joint effort' in result.message and 'at rest' in result.message


def test_the_grid_must_increase():
    s, qs, qss = straight(10)
    rows = joint_constraints(s[::-1].copy(), qs, qss, [1.0], [1.0])
    assert 'increasing' in parameterize(rows).message


def test_several_limit_sets_at_once_equal_one_at_a_time():
    s, qs, qss = straight(50)
    a = joint_constraints(s, qs, qss, [1.0], [0.5])
    b = joint_constraints(s, qs, qss, [2.0], [0.8])
    one, two = parameterize_each(a, None, [Limits(b.lo, b.hi, b.x_cap)])
    assert one.duration == pytest.approx(parameterize(a).duration, rel=1e-12)
    assert two.duration == pytest.approx(parameterize(b).duration, rel=1e-12)


def test_the_pruned_envelope_is_the_least_line_everywhere():
    rng = np.random.default_rng(3)
    w = rng.normal(size=(200, 7))
    p = rng.normal(size=(200, 7))
    p[rng.random((200, 7)) < 0.2] = -np.inf     # lines that do not count
    hi = rng.uniform(0.1, 5.0, 200)
    W, P, off = timing._envelope(w, p, hi, np.full(200, np.inf))
    for i in range(200):
        for k in np.linspace(0.0, hi[i], 17):
            full = np.min(np.where(np.isfinite(p[i]), w[i] * k - p[i], np.inf))
            kept = min((W[j] * k - P[j] for j in range(off[i], off[i + 1])), default=np.inf)
            assert kept == pytest.approx(full, abs=1e-12)


def test_the_maximum_velocity_curve_equals_the_pairs_of_lines():
    rng = np.random.default_rng(4)
    n, m = 300, 6
    al = rng.normal(size=(n, m))
    lo = -rng.uniform(0.1, 2.0, (n, m))
    hi = rng.uniform(0.1, 2.0, (n, m))
    x = timing._mvc(al, lo, hi, np.full(n, 1e6))
    pair = np.full(n, 1e6)
    for j in range(m):
        for k in range(m):
            slope = al[:, j] - al[:, k]
            bound = np.where(slope > 0, (hi[:, k] - lo[:, j]) / np.where(slope > 0, slope, 1), 1e6)
            pair = np.minimum(pair, bound)
    assert np.allclose(x, pair, rtol=1e-9, atol=1e-12)


def test_smoothing_makes_the_acceleration_continuous_and_keeps_the_ends():
    s, qs, qss = straight(200)
    result = parameterize(joint_constraints(s, qs, qss, [1.0], [0.5]))
    W = 0.1
    t = np.linspace(0.0, result.duration + W, 2001)
    sv, sd, sdd = smooth(result, t, W)
    assert sv[0] == pytest.approx(0.0, abs=1e-12) and sv[-1] == pytest.approx(4.0, abs=1e-9)
    assert sd[0] == pytest.approx(0.0, abs=1e-12) and sd[-1] == pytest.approx(0.0, abs=1e-9)
    assert np.all(np.diff(sv) >= -1e-12)
    # The bang-bang switch of 0.5 became a ramp: sddot moves little between close samples.
    assert np.max(np.abs(np.diff(sdd))) < 0.5 * 4 * (t[1] - t[0]) / W
    # Consistent: sdot is the derivative of s, sddot that of sdot.
    assert np.allclose(np.gradient(sv, t)[5:-5], sd[5:-5], atol=2e-3)
    assert np.allclose(np.gradient(sd, t)[5:-5], sdd[5:-5], atol=5e-2)
    # An average of a feasible timing: within the speed and acceleration limits.
    assert np.max(sd) <= 1.0 + 1e-9 and np.max(np.abs(sdd)) <= 0.5 + 1e-9
