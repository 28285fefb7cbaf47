"""Tests of the scripted operator's profile against a kinematic arm (no ROS).

The arm follows control's teleop reference exactly (operator_profile.simulate), so these check
the operator's decisions and the limits: where it goes, in what order, how fast, and that the
same seed makes the same operator. The simulator run is in tests/test_demo_bags.py.
"""
import math

from excavator_control.operator_profile import (DEMO_TELEOP, DIG_XYZ, OperatorProfile, PHASES,
                                                RETURN_PHASES, simulate, SwingShape, TRUCK_XY)
from excavator_control.teleop_reference import TeleopConfig, TeleopReference
import numpy as np
import pytest

Q0 = [0.0, -0.6, 1.5, 2.2]   # the simulator's start joints: pivot (7.0, 0, 2.95) m, q 3.1 rad
WALL_TOP = 2.5               # [m] of the bed's walls
HANG = 1.8                   # [m] the bucket reaches this far below the pivot (opening)
BED_HALF = (2.65, 1.2)       # [m] the bed's half sizes in the truck frame (walls included)


@pytest.fixture(scope='module')
def runs(kin):
    out = {}
    for side in ('left', 'right'):
        profile = OperatorProfile(side, seed=3)
        tele = TeleopReference(kin, TeleopConfig(**DEMO_TELEOP))
        t, q, commands, phases = simulate(profile, kin, Q0, tele)
        out[side] = (profile, t, q, commands, phases)
        back = OperatorProfile(side, seed=3, task='return')
        out[f'return_{side}'] = (back,) + simulate(back, kin, q[-1])
    return out


def _order(phases):
    return [p for i, p in enumerate(phases) if i == 0 or p != phases[i - 1]]


@pytest.mark.parametrize('side', ['left', 'right'])
def test_it_loads_in_order_and_stops_where_it_aimed(kin, runs, side):
    profile, t, q, _, phases = runs[side]
    order = _order(phases)
    # 'dump' (the swing done, the bucket still opening) is skipped when both end together.
    assert [p for p in order if p != 'dump'] == [p for p in PHASES if p != 'dump']
    end = kin.fk(q[-1])
    assert np.linalg.norm(end[:3] - np.append(profile.carry_xy, profile.carry_z)) < 0.06
    assert abs(end[3] - profile.dump_q) < 0.02
    assert 0.75 <= profile.dump_q <= 0.85 and 4.7 <= profile.carry_z <= 4.8
    # Over the bed's centre: the carry point is the centre pulled in by 0.55 to 0.75 m.
    bed = np.asarray(TRUCK_XY[side])
    assert 0.5 < np.linalg.norm(bed - end[:2]) < 0.8
    assert np.sign(end[1]) == (1.0 if side == 'left' else -1.0)
    assert t[-1] < 8.0


@pytest.mark.parametrize('side', ['left', 'right'])
def test_the_return_goes_back_to_the_dig_pose_high_until_clear_of_the_truck(kin, runs, side):
    profile, t, q, _, phases = runs[f'return_{side}']
    assert _order(phases) == list(RETURN_PHASES)
    end = kin.fk(q[-1])
    assert np.linalg.norm(end[:2] - np.asarray(DIG_XYZ[:2])) < 0.12
    assert abs(end[2] - DIG_XYZ[2]) < 0.06 and 2.1 <= end[3] <= 2.35
    assert t[-1] < 8.0
    task = kin.fk_batch(q)
    bed = np.asarray(TRUCK_XY[side])
    near = (np.abs(task[:, 0] - bed[0]) < BED_HALF[0] + HANG) & \
        (np.abs(task[:, 1] - bed[1]) < BED_HALF[1] + HANG)
    assert np.any(near) and task[near, 2].min() > WALL_TOP + HANG


def test_a_swing_with_the_lever_held_over_is_quicker_than_a_bell():
    """For the same peak acceleration the torque-limited swing needs less time."""
    swing = SwingShape(0.5)
    assert swing.peak_accel < 0.8 * 2 * math.pi
    assert swing.rate(0.0) == pytest.approx(0.0, abs=1e-9)
    assert swing.rate(1.0) == pytest.approx(0.0, abs=1e-6)
    u = np.linspace(0, 1, 2001)
    assert np.trapezoid([swing.rate(x) for x in u], u) == pytest.approx(1.0, rel=1e-3)
    with pytest.raises(ValueError):
        SwingShape(0.9)


@pytest.mark.parametrize('side', ['left', 'right'])
def test_the_bucket_is_over_the_walls_before_it_is_over_the_bed(kin, runs, side):
    _, _, q, _, _ = runs[side]
    task = kin.fk_batch(q)
    bed = np.asarray(TRUCK_XY[side])
    near = (np.abs(task[:, 0] - bed[0]) < BED_HALF[0] + HANG) & \
        (np.abs(task[:, 1] - bed[1]) < BED_HALF[1] + HANG)
    assert np.any(near)
    assert task[near, 2].min() > WALL_TOP + HANG


@pytest.mark.parametrize('side', ['left', 'right'])
def test_the_load_stays_in_until_the_dump(kin, runs, side):
    _, _, q, _, phases = runs[side]
    task = kin.fk_batch(q)
    before = np.array([p not in ('swing_and_dump', 'dump', 'done') for p in phases])
    assert task[before, 3].min() > 2.6     # q near pi: the bucket curled


@pytest.mark.parametrize('run', ['left', 'right', 'return_left', 'return_right'])
def test_speeds_stay_inside_the_machine_limits(kin, runs, run):
    _, t, q, commands, _ = runs[run]
    qd = np.gradient(q, t, axis=0)
    ratio = np.abs(qd).max(axis=0) / kin.velocity_limit
    assert np.all(ratio < 0.92), ratio
    assert np.all(np.isfinite(commands))
    # The swing's acceleration stays within the demonstrations' teleop limit (0.6 rad/s^2).
    qdd = np.gradient(qd[:, 0], t)
    assert np.abs(qdd).max() < 0.6 + 1e-6


def test_the_same_seed_makes_the_same_operator(kin):
    first = simulate(OperatorProfile('left', seed=7), kin, Q0)
    again = simulate(OperatorProfile('left', seed=7), kin, Q0)
    other = simulate(OperatorProfile('left', seed=8), kin, Q0)
    assert np.array_equal(first[1], again[1]) and np.array_equal(first[2], again[2])
    n = min(len(first[0]), len(other[0]))
    assert np.abs(first[1][:n] - other[1][:n]).max() > 0.01


def test_it_is_uneven_like_a_person(kin, runs):
    """Not a clean profile: the pace wavers and the lift hesitates (a dip in its z rate)."""
    profile, t, _, commands, phases = runs['left']
    lift = np.array([p in ('lift', 'lift_and_swing') for p in phases])
    vz = commands[lift, 2]
    peak = int(np.argmax(vz))
    rising_then = np.diff(vz[:peak])
    falling = np.diff(vz[peak:])
    # A hesitation makes the z rate fall and rise again on its way down.
    assert np.any(falling > 1e-4) or np.any(rising_then < -1e-4)
    assert len({round(profile.pace(x), 6) for x in np.linspace(0, 10, 50)}) > 10


def test_bad_sides_are_refused():
    with pytest.raises(ValueError):
        OperatorProfile('front')


def test_a_learned_dmp_replays_the_demonstration_within_1_cm(kin, runs):
    """What the planner does with the bag (demo.preprocess, DMP.fit), on the kinematic run."""
    # The planner's packages are in this workspace (ros2_ws/src): importable where this is.
    from excavator_dmp_planner import demo as demo_mod, dmp as dmp_mod, planner as planner_mod
    cfg = planner_mod.PlannerConfig()   # the planner's own DMP settings
    for side in ('left', 'right'):
        _, t, q, _, _ = runs[side]
        task = kin.fk_batch(q)
        demo = demo_mod.preprocess(t, task)
        dmp = dmp_mod.DMP.fit([demo], config=dmp_mod.DMPConfig(n_basis=cfg.n_basis, K=cfg.K,
                                                               alpha=cfg.alpha))
        # As the planner plans: the DMP until near the goal, then the finishing blend.
        plan = dmp.plan(demo.pos[0], demo.pos[-1], tau=dmp.tau, dt=0.01,
                        pos_tol=np.array([cfg.pos_tol / math.sqrt(3)] * 3 + [cfg.q_tol]),
                        vel_tol=cfg.vel_tol, max_duration=3.0 * dmp.tau,
                        earliest=cfg.earliest)
        plan = dmp_mod.finish(plan, cfg.finish_time)
        got = np.column_stack([np.interp(demo.t, plan.t, plan.pos[:, k]) for k in range(3)])
        rms = float(np.sqrt(np.mean(np.sum((got - demo.pos[:, :3]) ** 2, axis=1))))
        assert rms < 0.01, f'{side}: {rms * 1000:.1f} mm'
        # It settles at its goal instead of running on past it.
        assert plan.reached and plan.t[-1] < 1.2 * dmp.tau
        after = plan.pos[plan.t > demo.t[-1]] - demo.pos[-1]
        assert np.abs(after[:, :3]).max() < 0.01 and np.abs(after[:, 3]).max() < 0.03
