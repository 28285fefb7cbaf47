"""Keeping plans clear: the bend's profile, and plan_load's checks (with primitives learned from
the shipped demonstrations) against the truck of a load that hit its cab (evaluate.sh 8
--single-pass --seed 20261217, load 4), poles and a blocked swing."""
from dataclasses import replace
import math
from pathlib import Path

from excavator_description.collision import Cylinder, MachineCollision
from excavator_dmp_planner.avoid import bend, window
from excavator_dmp_planner.dmp import Plan
from excavator_dmp_planner.planner import LoadGoalState, Planner
import numpy as np
import pytest

BAGS = Path(__file__).resolve().parents[4] / 'bags'
# The load that touched the truck's cab on its way back (issue 13).
TRUCK = (1.7262932466508218, 5.070004272870537, -0.1758868748458169, 2.5)
GOAL = np.array([1.597718146346803, 4.698906102490303, 4.758440889997706, 0.6])
START = np.array([0.0, -0.60, 1.50, 2.20])     # the simulator's start joints [rad]


def test_window_is_smooth_and_flat_where_it_must_be():
    t = np.linspace(0.0, 5.0, 5001)
    w, dw, ddw = window(t, 2.0, 3.0, 0.5)
    assert np.all(w[t <= 1.5] == 0.0) and np.all(w[t >= 3.5] == 0.0)
    assert np.allclose(w[(t >= 2.0) & (t <= 3.0)], 1.0)
    h = t[1] - t[0]
    np.testing.assert_allclose(np.gradient(w, h), dw, atol=2e-3)
    np.testing.assert_allclose(np.gradient(dw, h), ddw, atol=0.2)    # of a peak of 23
    # Continuous to the second derivative: its steps are bounded by the jerk, 60 / ramp^3.
    assert np.max(np.abs(np.diff(ddw))) <= 60.0 / 0.5 ** 3 * h * 1.01


@pytest.mark.parametrize('kind', ['lift', 'shift', 'curl'])
def test_bend_rates_are_the_derivatives_of_its_positions(kind):
    t = np.linspace(0.0, 4.0, 4001)
    ang = 1.2 * np.sin(0.5 * t)
    pos = np.column_stack([6 * np.cos(ang), 6 * np.sin(ang), 4 + 0.2 * t, np.full_like(t, 2.0)])
    h = t[1] - t[0]
    vel = np.gradient(pos, h, axis=0)
    acc = np.gradient(vel, h, axis=0)
    path = Plan(t, pos, vel, acc, True, np.zeros(4), pos[0], pos[-1], 4.0)
    out = bend(path, kind, 0.7, 1.5, 2.5, 0.6)
    np.testing.assert_allclose(out.pos[[0, -1]], pos[[0, -1]])
    np.testing.assert_allclose(np.gradient(out.pos, h, axis=0)[5:-5], out.vel[5:-5], atol=2e-3)
    np.testing.assert_allclose(np.gradient(out.vel, h, axis=0)[5:-5], out.acc[5:-5], atol=0.1)
    mid = np.argmin(np.abs(t - 2.0))
    if kind == 'lift':
        assert math.isclose(out.pos[mid, 2] - pos[mid, 2], 0.7)
    elif kind == 'curl':
        assert math.isclose(out.pos[mid, 3] - pos[mid, 3], 0.7)
        np.testing.assert_allclose(out.pos[:, :3], pos[:, :3])
    else:
        r0, r1 = np.hypot(*pos[mid, :2]), np.hypot(*out.pos[mid, :2])
        assert math.isclose(r1 - r0, 0.7, abs_tol=1e-9)


@pytest.fixture(scope='module')
def planner(kin, tmp_path_factory):
    """load_left and return_left learned from the shipped demonstrations, as run_demo.sh
    learns them."""
    p = Planner(str(tmp_path_factory.mktemp('library')), kinematics=kin)
    for name in ('load_left', 'return_left'):
        res = p.learn(str(BAGS / f'demo_{name}'), name)
        assert res.success, res.message
    return p


@pytest.fixture(scope='module')
def machine():
    return MachineCollision()


def _executed_clearance(planner, machine, result, around, seed):
    """The least clearance of the plan as control gets it: at every 10 ms sample, IK'd (the
    bound between samples would take up to 2 cm off)."""
    ik = planner.kin.ik_trajectory(result.plan.pos, None, seed)
    assert ik.success
    return machine.clearance(ik.q, around, near=1.0, between=False).distance


@pytest.mark.parametrize('timing', ['optimal', 'demonstration'])
def test_the_return_that_hit_the_cab_is_bent_over_it(planner, machine, kin, timing):
    home = kin.fk(START)
    back = np.r_[home[:3], 2.2]
    at_goal = kin.ik(GOAL, START).q
    blind = planner.plan('return_left', joints=at_goal, goal=back, timing=timing,
                         payload_kg=0.0)
    assert blind.success and blind.clearance == math.inf and blind.bend == ''
    cab = planner._obstacles(LoadGoalState(GOAL, 'left', 0.0, TRUCK), [])
    # As it was planned before, the path comes within a few cm of the cab.
    assert _executed_clearance(planner, machine, blind, cab, at_goal) < 0.1
    seen = planner.plan('return_left', joints=at_goal, goal=back, timing=timing,
                        payload_kg=0.0, load_goal=LoadGoalState(GOAL, 'left', 0.0, TRUCK))
    assert seen.success, seen.message
    assert seen.bend.startswith('lift'), seen.message
    assert seen.clearance >= planner.config.avoid.clearance
    assert 'truck cab' in seen.message
    assert _executed_clearance(planner, machine, seen, cab, at_goal) \
        >= planner.config.avoid.clearance - 0.01
    np.testing.assert_allclose(seen.plan.pos[-1], back, atol=1e-6)
    np.testing.assert_allclose(seen.plan.pos[0], kin.fk(at_goal), atol=1e-6)


# A truck close to the machine (5.08 m) with its cab in the swing (evaluate.sh 40 --single-pass
# --seed 40, load 33): the load's path passed 0.11 m into the cab's clearance, a lift put the
# path out of reach, and the load was refused. The perceived goal is perception's for the true
# pose.
CLOSE_TRUCK = (-0.24082697490242055, 5.0792316664917845, -0.10842806549367956, 2.5)
CLOSE_GOAL = np.array([-0.22253974384780167, 4.693539477721371, 4.758440889997706, 0.6])


@pytest.mark.parametrize('timing', ['optimal', 'demonstration'])
def test_a_load_over_a_close_cab_is_bent_by_curling_the_bucket(planner, machine, timing):
    state = LoadGoalState(CLOSE_GOAL, 'left', 0.0, CLOSE_TRUCK)
    # With the load's pitch held until over the bed (carry.py), the bucket is curled on its
    # way over the cab anyway: clear without a bend. The bend is what this test is about.
    held = planner.plan('load_left', joints=START, timing=timing, load_goal=state,
                        payload_kg=1600.0)
    assert held.success and held.bend == '' and 'pitch held' in held.message, held.message
    assert _executed_clearance(planner, machine, held, planner._obstacles(state, []), START) \
        >= planner.config.avoid.clearance - 0.01
    planner.config.hold_load = False
    try:
        seen = planner.plan('load_left', joints=START, timing=timing, load_goal=state,
                            payload_kg=1600.0)
    finally:
        planner.config.hold_load = True
    assert seen.success, seen.message
    assert seen.bend.startswith('curl'), seen.message
    cab = planner._obstacles(state, [])
    assert _executed_clearance(planner, machine, seen, cab, START) \
        >= planner.config.avoid.clearance - 0.01
    np.testing.assert_allclose(seen.plan.pos[-1], CLOSE_GOAL, atol=1e-6)
    # Without the truck in view, the same load's path comes too close to the cab.
    blind = planner.plan('load_left', joints=START, goal=CLOSE_GOAL, timing=timing,
                         payload_kg=1600.0)
    assert blind.success and blind.bend == ''
    assert _executed_clearance(planner, machine, blind, cab, START) \
        < planner.config.avoid.clearance


# A close truck (evaluate.sh 100 --single-pass --seed 1000, load 83) whose load path, from the
# simulator's start, passed the boom's raise limit (-1.135 rad) by up to 1 mrad mid-swing: refused.
REACH_TRUCK = (-0.9395238688536948, 5.078074705519235, -0.21123036344266208, 2.5)
REACH_GOAL = np.array([-0.8692767600510313, 4.698392955888016, 4.758440889997706, 0.6])


def test_a_path_past_the_reach_inside_is_bent_back_into_it(planner, machine):
    """The optimal timing (the autonomous load's). With the demonstration's timing this load
    is refused: the bent path, slowed down, still exceeds the joint speeds (1.13x)."""
    state = LoadGoalState(REACH_GOAL, 'left', 0.0, REACH_TRUCK)
    seen = planner.plan('load_left', joints=START, timing='optimal', load_goal=state,
                        payload_kg=1600.0)
    assert seen.success, seen.message
    assert 'into reach' in seen.message, seen.message
    assert seen.bend.split(', ')[0] in ('shift +0.25 m', 'lift -0.25 m', 'shift +0.50 m'), \
        seen.bend
    ik = planner.kin.ik_trajectory(seen.plan.pos, None, START)
    assert ik.success, ik.reason                      # every executed sample within limits
    cab = planner._obstacles(state, [])
    assert _executed_clearance(planner, machine, seen, cab, START) \
        >= planner.config.avoid.clearance - 0.01
    np.testing.assert_allclose(seen.plan.pos[-1], REACH_GOAL, atol=1e-6)
    # Without the bends into reach, the same load is refused at the boom's limit.
    avoid = planner.config.avoid
    planner.config.avoid = replace(avoid, reach_bends=())
    try:
        refused = planner.plan('load_left', joints=START, timing='optimal', load_goal=state,
                               payload_kg=1600.0)
    finally:
        planner.config.avoid = avoid
    assert not refused.success and 'boom_joint' in refused.message, refused.message


def test_into_reach_keeps_start_and_goal_and_says_when_they_are_out():
    from excavator_dmp_planner.avoid import AvoidConfig, into_reach
    t = np.linspace(0.0, 2.0, 201)
    pos = np.column_stack([np.linspace(6, 4, 201), np.zeros(201), np.full(201, 3.0),
                           np.full(201, 2.0)])
    path = Plan(t, pos, np.zeros_like(pos), np.zeros_like(pos), True, np.zeros(4), pos[0],
                pos[-1], 2.0)
    bad = np.zeros(201, bool)
    bad[[0, 5]] = True
    out, q, why = into_reach(path, bad, lambda task, seed: np.zeros((len(task), 4)),
                             np.zeros(4), AvoidConfig())
    assert out is None and 'start or goal' in why
    bad[:] = False
    bad[90:110] = True
    calls = []

    def solve(task, seed):           # reachable only once pushed out by 0.5 m at t = 1 s
        calls.append(task[100, 0])
        return np.zeros((len(task), 4)) if task[100, 0] >= 5.0 + 0.5 - 1e-9 else None
    out, q, why = into_reach(path, bad, solve, np.zeros(4), AvoidConfig())
    assert out is not None and why.startswith('shift +0.50 m')
    np.testing.assert_allclose(out.pos[[0, -1]], pos[[0, -1]])
    assert len(calls) == 3           # shift +0.25, lift -0.25, shift +0.50


def _swing_point(planner, kin, share):
    """The bucket pivot's (x, y) at a share of the load's path, and its reach [m]."""
    result = planner.plan('load_left', joints=START, goal=GOAL, timing='optimal')
    assert result.success
    i = int(share * (len(result.plan.t) - 1))
    p = result.plan.pos[i]
    return p[:2], float(np.hypot(*p[:2])), float(p[2])


@pytest.mark.parametrize('height,how', [(3.5, 'lift'), (4.5, 'shift')])
def test_a_pole_in_the_swing_is_avoided(planner, machine, kin, height, how):
    """A pole where the bucket passes: a low one is lifted over, a tall one gone around."""
    xy, _, _ = _swing_point(planner, kin, 0.45)
    pole = Cylinder('obstacle 1', float(xy[0]), float(xy[1]), 0.3, height)
    result = planner.plan('load_left', joints=START, goal=GOAL, timing='optimal',
                          obstacles=[pole])
    assert result.success, result.message
    assert result.bend.startswith(how), result.message
    assert result.clearance >= planner.config.avoid.clearance
    assert _executed_clearance(planner, machine, result, [pole], START) \
        >= planner.config.avoid.clearance - 0.01


def test_a_blocked_swing_is_refused_with_the_obstacle_and_its_distance(planner, kin):
    xy, _, _ = _swing_point(planner, kin, 0.5)
    u = xy / np.linalg.norm(xy)
    # A wall of tall poles across the swing, from just off the tracks out past the reach.
    poles = [Cylinder(f'obstacle {i}', float(u[0] * r), float(u[1] * r), 0.5, 9.0)
             for i, r in enumerate(np.arange(3.6, 11.0, 0.8))]
    result = planner.plan('load_left', joints=START, goal=GOAL, timing='optimal',
                          obstacles=poles)
    assert not result.success
    assert 'obstacle' in result.message and 'bends tried' in result.message, result.message
    assert result.obstacle.startswith('obstacle ')
    assert result.clearance < planner.config.avoid.clearance
    assert f'{result.clearance:.2f} m' in result.message


def test_an_obstacle_on_the_undercarriage_is_named_so(planner):
    on_tracks = Cylinder('obstacle 0', 2.0, 1.5, 0.5, 3.0)
    result = planner.plan('load_left', joints=START, goal=GOAL, obstacles=[on_tracks])
    assert not result.success
    assert 'undercarriage' in result.message and 'obstacle 0' in result.message, result.message
