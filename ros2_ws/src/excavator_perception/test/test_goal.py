"""The dump goal: over the bed, clear of the walls, reachable, on the truck's side."""
import math

from excavator_description.kinematics import ExcavatorKinematics
from excavator_perception.goal import GoalConfig, GoalPlanner, side_of
import numpy as np
import pytest


@pytest.fixture(scope='module')
def planner(machine, truck_model):
    return GoalPlanner(GoalConfig(), ExcavatorKinematics(), machine, truck_model)


def _bucket_world(machine, joints):
    """Corners of the bucket's geoms [m], of its mouth, and the cavity centre, in base_link."""
    machine.set_joints(joints)
    corners = []
    for g in machine.geoms():
        if g.body == 'bucket':
            for s in np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)]):
                corners.append(g.pos + g.rot @ (s * g.size[:3]))
    bid = machine.bucket_id
    pivot, rot = machine.data.xpos[bid], machine.data.xmat[bid].reshape(3, 3)
    # The mouth: between the rear plate and the lip, the side plates, at z = 0 (excavator.xml).
    mouth = np.array([pivot + rot @ [x, y, 0.0] for x in (0.12, 1.49) for y in (-0.56, 0.56)])
    return np.array(corners), mouth, pivot + rot @ [0.8, 0.0, 0.4]


@pytest.mark.parametrize('truck', [(1.0, 6.0, 0.0), (0.5, -5.5, 0.3), (-2.0, 6.5, -0.4),
                                   (3.0, 7.0, 0.5)])
def test_the_goal_is_over_the_bed_clear_and_reachable(planner, machine, truck):
    x, y, yaw = truck
    goal, why = planner.plan(x, y, yaw, 2.5)
    assert goal is not None, why
    assert goal.side == side_of(y) == ('left' if y > 0 else 'right')
    assert goal.goal[3] == pytest.approx(GoalConfig().q_dump)
    np.testing.assert_allclose(ExcavatorKinematics().fk(goal.joints), goal.goal, atol=1e-6)
    corners, mouth, cavity = _bucket_world(machine, goal.joints)
    # The bucket's lowest point is the clearance over the walls' top at the pitch where it
    # hangs deepest, opening (the bucket joint alone: the pivot stays) from q_carry to q_dump.
    cfg = GoalConfig()
    lowest = []
    for q in np.linspace(cfg.q_dump, cfg.q_carry, 60):
        joints = np.array(goal.joints, dtype=float)
        joints[3] += q - cfg.q_dump
        lowest.append(_bucket_world(machine, joints)[0][:, 2].min())
    # ... or the top clearance over the cab's roof (2.8 m), whichever is higher.
    assert min(lowest) == pytest.approx(max(2.5 + goal.clearance, 2.8 + cfg.top_clearance),
                                        abs=5e-3)
    assert corners[:, 2].min() > 2.5 + goal.clearance + 0.5   # at q_dump alone: far higher
    assert goal.clearance >= 0.2
    # The mouth is over the inside of the bed (0.1 m in); the cavity over the bed's centre.
    c, s = math.cos(yaw), math.sin(yaw)
    d = mouth[:, :2] - [x, y]
    lx, ly = c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]
    assert np.all(np.abs(lx) < 2.5) and np.all(np.abs(ly) < 1.05)
    assert math.hypot(cavity[0] - x, cavity[1] - y) <= abs(goal.shift) + 1e-6


def test_the_preferred_goal_keeps_the_full_clearance_and_the_centre(planner):
    goal, _ = planner.plan(1.0, 6.0, 0.0, 2.5)
    assert goal.clearance == pytest.approx(0.3) and goal.shift == 0.0


def test_a_higher_bed_raises_the_goal(planner):
    low, _ = planner.plan(1.0, 6.0, 0.0, 2.5)
    high, _ = planner.plan(1.0, 6.0, 0.0, 2.8)
    assert high.goal[2] == pytest.approx(low.goal[2] + 0.3)


def test_a_truck_out_of_reach_gets_no_goal(planner):
    goal, why = planner.plan(0.0, 12.0, 0.0, 2.5)
    assert goal is None
    assert 'no reachable dump goal' in why and '12.00 m' in why
    goal, why = planner.plan(math.nan, 6.0, 0.0, 2.5)
    assert goal is None and 'not finite' in why


def test_a_close_truck_moves_the_dump_point_within_the_bed(planner):
    goal, why = planner.plan(1.0, 5.0, 0.0, 2.5)
    assert goal is not None, why
    assert goal.shift > 0.0     # out from the bed's centre, so that the boom reaches it
    goal, why = planner.plan(0.0, 3.0, 0.0, 2.5)  # too close for any goal
    assert goal is None and 'no reachable dump goal' in why
