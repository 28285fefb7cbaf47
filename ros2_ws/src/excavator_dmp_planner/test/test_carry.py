"""The load kept in the bucket until it is over the bed (carry.py): the pitch held, its
derivatives, and plan_load's loads from the dig's end pitch with the shipped load_left."""
from pathlib import Path

from excavator_common.heightfield import BUCKET_TIP
from excavator_description.collision import TruckGeometry
from excavator_dmp_planner.carry import hold_pitch, lip_points, over_bed
from excavator_dmp_planner.dmp import Plan
from excavator_dmp_planner.planner import LoadGoalState, Planner
import numpy as np
import pytest

BAGS = Path(__file__).resolve().parents[4] / 'bags'
INSIDE = ((-2.6, 2.6), (-1.16, 1.16))
TRUCK = (1.0, 6.0, 0.0)


def _swing(q0=3.08, q1=0.6, n=2001):
    """A swing at 6 m from bearing 0 to 80 deg over 4 s, the pitch opening linearly."""
    t = np.linspace(0.0, 4.0, n)
    s = t / 4.0
    ang = np.radians(80.0) * s
    pos = np.column_stack([6.0 * np.cos(ang), 6.0 * np.sin(ang), 4.5 + 0 * t, q0 + (q1 - q0) * s])
    h = t[1] - t[0]
    vel = np.gradient(pos, h, axis=0)
    acc = np.gradient(vel, h, axis=0)
    return Plan(t=t, pos=pos, vel=vel, acc=acc, reached=True, overshoot=np.zeros(4),
                x0=pos[0], g=pos[-1], tau=4.0)


def test_the_bed_and_the_lip_in_the_frames():
    # The cutting edge of a level bucket (q = pi: its chord back towards the swing axis).
    lip = lip_points(np.array([[6.0, 0.0, 3.0, np.pi]]), BUCKET_TIP)
    assert lip[0] == pytest.approx([4.5, 0.0], abs=1e-9)
    xy = np.array([[1.0, 6.0], [1.0, 7.0], [3.5, 6.0], [1.0, 4.9]])
    assert over_bed(xy, TRUCK, INSIDE, 0.3).tolist() == [True, False, False, False]
    turned = over_bed(np.array([[1.0, 7.5]]), (1.0, 6.0, np.pi / 2), INSIDE, 0.3)
    assert turned.tolist() == [True]
    (x0, x1), (y0, y1) = TruckGeometry().bed_inside()
    assert (x0, x1, y0, y1) == pytest.approx((*INSIDE[0], *INSIDE[1]), abs=0.01)


def test_the_pitch_is_held_until_over_the_bed_then_released_smoothly():
    plan = _swing()
    held, t_k = hold_pitch(plan, TRUCK, INSIDE, BUCKET_TIP, 0.3, 0.5)
    assert t_k is not None and 2.0 < t_k < 4.0
    before = plan.t < t_k
    assert np.allclose(held.pos[before, 3], plan.pos[0, 3])          # held at the start's
    after = plan.t > t_k + 0.5
    assert np.allclose(held.pos[after, 3], plan.pos[after, 3])       # the primitive's again
    assert np.array_equal(held.pos[:, :3], plan.pos[:, :3])          # the path's x, y, z kept
    assert held.pos[-1, 3] == pytest.approx(plan.pos[-1, 3])         # the same dump
    # The rates are the derivatives of the positions (the planner times the path with them).
    h = plan.t[1] - plan.t[0]
    np.testing.assert_allclose(np.gradient(held.pos[:, 3], h), held.vel[:, 3], atol=2e-3)
    # (within the jerk's step: 60 gap / release^3 h, about 0.9 rad/s^2 here)
    gap = plan.pos[0, 3] - np.min(plan.pos[:, 3])
    np.testing.assert_allclose(np.gradient(held.vel[:, 3], h), held.acc[:, 3],
                               atol=60.0 * gap / 0.5 ** 3 * h)
    assert plan.pos[0, 3] != plan.pos[-1, 3] and plan is not held    # the input is not changed
    assert np.allclose(plan.pos[:, 3], _swing().pos[:, 3])


def test_nothing_is_held_away_from_the_bed_or_when_the_pitch_does_not_open():
    plan = _swing()
    far, t_far = hold_pitch(plan, (1.0, 16.0, 0.0), INSIDE, BUCKET_TIP, 0.3, 0.5)
    assert t_far is None and far is plan
    closed = _swing(q0=1.0, q1=1.5)
    same, t_same = hold_pitch(closed, TRUCK, INSIDE, BUCKET_TIP, 0.3, 0.5)
    assert t_same is None and same is closed
    with pytest.raises(ValueError, match='release'):
        hold_pitch(plan, TRUCK, INSIDE, BUCKET_TIP, 0.3, 0.0)


@pytest.fixture(scope='module')
def planner(kin, tmp_path_factory):
    p = Planner(str(tmp_path_factory.mktemp('library')), kinematics=kin)
    res = p.learn(str(BAGS / 'demo_load_left'), 'load_left')
    assert res.success, res.message
    return p


def test_a_full_load_from_the_dig_keeps_its_pitch_until_over_the_perceived_bed(planner):
    start = (6.2, 1.0, 3.0, 3.08)      # where a dig ends, curled
    goal = np.array([0.9, 5.6, 4.76, 0.6])
    truck = (1.0, 6.0, 0.0, 2.5)
    seen = LoadGoalState(goal, 'left', 0.0, truck)
    full = planner.plan('load_left', start=start, goal=goal, timing='optimal', load_goal=seen,
                        payload_kg=1600.0)
    blind = planner.plan('load_left', start=start, goal=goal, timing='optimal',
                         payload_kg=1600.0)
    empty = planner.plan('load_left', start=start, goal=goal, timing='optimal',
                         load_goal=seen, payload_kg=0.0)
    for r in (full, blind, empty):
        assert r.success, r.message
    assert 'the pitch held at 3.08 rad until over the bed' in full.message
    assert 'pitch held' not in blind.message and 'pitch held' not in empty.message
    # Curled while the pivot is not over the bed; the primitive opens it there without.
    p, b = full.plan.pos, blind.plan.pos
    assert np.all(p[~over_bed(p[:, :2], truck[:3], INSIDE, 0.0), 3] >= 3.08 - 1e-6)
    assert np.min(b[~over_bed(b[:, :2], truck[:3], INSIDE, 0.0), 3]) < 3.08 - 0.3
    assert full.duration < blind.duration + 1.5   # the opening over the bed costs a little
    assert np.allclose(p[-1], goal, atol=1e-6)
