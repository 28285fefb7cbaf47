"""The scripted operator's dig (no ROS): where it goes, kinematically (perfect tracking)."""
import math

from excavator_control.dig_profile import DigProfile, LOAD_START, pile_surface, TIP
from excavator_control.operator_profile import simulate
from excavator_description.kinematics import ExcavatorKinematics
import numpy as np
import pytest

KIN = ExcavatorKinematics()


def test_pile_surface_is_the_simulators_starting_frustum():
    # The default 30 t pile: a cone-like frustum 1.8 m high with 30 deg slopes.
    assert pile_surface(0.0) == pytest.approx(1.8)
    run = 1.8 / math.tan(math.radians(30.0))
    volume = sum(pile_surface(r) * 2 * math.pi * r * 0.001 for r in np.arange(0.0005, 6, 0.001))
    assert volume == pytest.approx(30000.0 / 1600.0, rel=0.01)
    assert pile_surface(run + 0.1) == 0.0


def _run(task, q0, seed=3):
    profile = DigProfile(task=task, seed=seed)
    t, joints, _, phases = simulate(profile, KIN, q0, duration=40.0)
    return profile, t, joints, phases


def test_the_approach_and_the_dig_go_into_the_face_and_end_at_the_loads_start():
    q0 = KIN.ik(np.array([7.0, 0.0, 2.95, 2.2])).q
    approach, _, joints, _ = _run('approach', q0)
    np.testing.assert_allclose(KIN.fk(joints[-1]), approach.entry, atol=0.05)
    dig, t, joints, phases = _run('dig', joints[-1])
    # (with perfect tracking the settle is over in the step it begins)
    seen = [p for p in dict.fromkeys(phases) if p != 'settle']
    assert seen == ['wait', 'penetrate', 'drag', 'curl', 'lift', 'done']
    task = np.array([KIN.fk(q) for q in joints])
    np.testing.assert_allclose(task[-1], LOAD_START, atol=0.05)
    # The tip went `depth` under the face at the entry.
    tip_r = np.hypot(task[:, 0], task[:, 1]) + TIP * np.cos(task[:, 3])
    tip_z = task[:, 2] - TIP * np.sin(task[:, 3])
    k = int(np.argmin(tip_z))
    assert tip_z[k] == pytest.approx(dig.surface(tip_r[k]) - dig.depth, abs=0.08)
    assert t[-1] < 20.0


def test_a_seed_gives_the_same_dig_and_another_seed_another():
    a, b, c = DigProfile(seed=5), DigProfile(seed=5), DigProfile(seed=6)
    assert a.depth == b.depth and a.drag == b.drag and a.face_r == b.face_r
    assert (a.depth, a.drag) != (c.depth, c.drag)


def test_a_pile_out_of_reach_is_refused():
    with pytest.raises(ValueError, match='6 to 12 m'):
        DigProfile(pile_xy=(20.0, 0.0))
    with pytest.raises(ValueError, match='task must be'):
        DigProfile(task='load')
