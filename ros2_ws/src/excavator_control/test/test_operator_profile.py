"""Tests of the scripted operator's profile against a kinematic arm (no ROS).

The arm follows control's teleop reference exactly (operator_profile.simulate), so these check
the operator's decisions and the limits: where it goes, in what order, how fast, and that the
same seed makes the same operator. The simulator run is in tests/test_demo_bags.py.
"""
import math

from excavator_control.operator_profile import OperatorProfile, PHASES, simulate, TRUCK_XY
from excavator_control.teleop_reference import TeleopReference
from excavator_description.kinematics import ExcavatorKinematics
import numpy as np
import pytest

Q0 = [0.0, -0.6, 1.5, 2.2]   # the simulator's start joints: pivot (7.0, 0, 2.95) m, q 3.1 rad
WALL_TOP = 2.5               # [m] of the bed's walls
HANG = 1.5                   # [m] the bucket reaches this far below the pivot
BED_HALF = (2.65, 1.2)       # [m] the bed's half sizes in the truck frame (walls included)


@pytest.fixture(scope='module')
def kin():
    return ExcavatorKinematics()


@pytest.fixture(scope='module')
def runs(kin):
    out = {}
    for side in ('left', 'right'):
        profile = OperatorProfile(side, seed=3)
        tele = TeleopReference(kin)
        t, q, commands, phases = simulate(profile, kin, Q0, tele)
        out[side] = (profile, t, q, commands, phases)
    return out


@pytest.mark.parametrize('side', ['left', 'right'])
def test_it_loads_in_order_and_stops_where_it_aimed(kin, runs, side):
    profile, t, q, _, phases = runs[side]
    order = [p for i, p in enumerate(phases) if i == 0 or p != phases[i - 1]]
    assert [p for p in order if p != 'settle'] == [p for p in PHASES if p != 'settle']
    end = kin.fk(q[-1])
    assert np.linalg.norm(end[:2] - profile.carry_xy) < 0.03
    assert abs(end[2] - profile.carry_z) < 0.03
    assert abs(end[3] - profile.dump_q) < 0.01
    assert 0.75 <= profile.dump_q <= 0.85 and 4.5 <= profile.carry_z <= 4.7
    # Over the bed's centre: the carry point is the centre pulled in by 0.55 to 0.75 m.
    bed = np.asarray(TRUCK_XY[side])
    assert 0.5 < np.linalg.norm(bed - end[:2]) < 0.8
    assert np.sign(end[1]) == (1.0 if side == 'left' else -1.0)
    assert t[-1] < 25.0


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
    before = np.array([p not in ('dump', 'done') for p in phases])
    assert task[before, 3].min() > 2.9     # q near pi: the bucket curled


@pytest.mark.parametrize('side', ['left', 'right'])
def test_speeds_stay_well_inside_the_machine_limits(kin, runs, side):
    _, t, q, commands, _ = runs[side]
    qd = np.gradient(q, t, axis=0)
    ratio = np.abs(qd).max(axis=0) / kin.velocity_limit
    assert np.all(ratio < 0.85), ratio
    assert np.all(np.isfinite(commands))
    # The swing's acceleration stays under control's teleop limit (0.3 rad/s^2): the
    # reference did what the operator asked.
    qdd = np.gradient(qd[:, 0], t)
    assert np.abs(qdd).max() < 0.3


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
    dmp_mod = pytest.importorskip('excavator_dmp_planner.dmp')
    demo_mod = pytest.importorskip('excavator_dmp_planner.demo')
    planner_mod = pytest.importorskip('excavator_dmp_planner.planner')
    cfg = planner_mod.PlannerConfig()   # the planner's own DMP settings
    for side in ('left', 'right'):
        _, t, q, _, _ = runs[side]
        task = kin.fk_batch(q)
        demo = demo_mod.preprocess(t, task)
        dmp = dmp_mod.DMP.fit([demo], config=dmp_mod.DMPConfig(n_basis=cfg.n_basis, K=cfg.K,
                                                               alpha=cfg.alpha))
        plan = dmp.plan(demo.pos[0], demo.pos[-1], tau=dmp.tau, dt=0.01,
                        pos_tol=np.array([1e-3 / math.sqrt(3)] * 3 + [2e-3]), vel_tol=5e-3,
                        max_duration=3.0 * dmp.tau)
        got = np.column_stack([np.interp(demo.t, plan.t, plan.pos[:, k]) for k in range(3)])
        rms = float(np.sqrt(np.mean(np.sum((got - demo.pos[:, :3]) ** 2, axis=1))))
        assert rms < 0.01, f'{side}: {rms * 1000:.1f} mm'
        # It settles at its goal instead of running on past it.
        assert plan.reached and plan.t[-1] < 1.6 * dmp.tau
        after = plan.pos[plan.t > demo.t[-1]] - demo.pos[-1]
        assert np.abs(after[:, :3]).max() < 0.01 and np.abs(after[:, 3]).max() < 0.03
