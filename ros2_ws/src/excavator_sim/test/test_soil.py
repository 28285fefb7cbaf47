"""Tests of the soil's height fields (no MuJoCo, no ROS): mass moves, it is never made or lost."""
import math

from excavator_sim.soil import earthmoving_force, HeightField, make_pile, SoilConfig
import numpy as np
import pytest


def _flat_rot(pitch: float) -> np.ndarray:
    """Rotation about y by `pitch` (positive: x towards -z), as the machine's pitch joints."""
    c, s = math.cos(pitch), math.sin(pitch)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def test_the_pile_holds_its_mass_at_its_slopes():
    cfg = SoilConfig(pile_xy=(9.0, -1.5), pile_mass=30000.0)
    pile = make_pile(cfg)
    assert pile.total() == pytest.approx(30000.0, rel=1e-12)
    h = pile.heights()
    assert h.max() <= cfg.pile_height * (1.0 + 1e-6) + 1e-9
    assert pile.surface(9.0, -1.5) == pytest.approx(h.max(), rel=0.02)
    # Slopes no steeper than the pile's angle (plus one cell's rounding of the top's edge).
    steep = max(np.abs(np.diff(h, axis=0)).max(), np.abs(np.diff(h, axis=1)).max()) / cfg.cell
    assert steep <= math.tan(cfg.pile_angle) * 1.05
    # The edge of the field stays on the ground: nothing lies against its border.
    assert h[0].max() == h[-1].max() == h[:, 0].max() == h[:, -1].max() == 0.0


def test_a_pile_that_does_not_fit_is_refused_with_the_fix():
    with pytest.raises(ValueError, match='enlarge pile_half_size'):
        make_pile(SoilConfig(pile_mass=200000.0, pile_half_size=3.0))
    with pytest.raises(ValueError, match='pile_angle'):
        SoilConfig(pile_angle=math.radians(40.0)).validate()


def test_relax_conserves_mass_and_brings_slopes_to_repose():
    f = HeightField(0.0, 0.0, 30, 30, 0.1, 1600.0)
    f.mass[15, 15] = 5000.0  # a column 3.1 m high on one cell
    before = f.total()
    for _ in range(400):
        f.relax(math.radians(35.0), iterations=8)
    assert f.total() == pytest.approx(before, rel=1e-12)
    assert (f.mass >= 0.0).all()
    h = f.heights()
    steep = max(np.abs(np.diff(h, axis=0)).max(), np.abs(np.diff(h, axis=1)).max()) / f.cell
    assert steep <= math.tan(math.radians(35.0)) * 1.1


def test_deposit_spreads_a_mass_over_its_radius():
    f = HeightField(-1.0, -1.0, 21, 21, 0.1, 1600.0)
    assert f.deposit(0.0, 0.0, 16.0, 0.25) == 16.0
    assert f.total() == pytest.approx(16.0)
    assert (f.mass > 0).sum() > 9  # more than the nearest column
    assert f.deposit(5.0, 5.0, 16.0, 0.25) == 0.0  # off the field: not taken
    assert f.total() == pytest.approx(16.0)


def _ground_field():
    """A flat layer of soil 1 m thick, 6 x 4 m."""
    f = HeightField(0.0, 0.0, 61, 41, 0.1, 1600.0)
    f.mass[:] = 1.0 * f.kg_per_m
    return f


BOX = ((0.0, 1.5), (-0.6, 0.6), (0.0, 0.8))


def test_a_cut_takes_what_the_box_sweeps_and_conserves_mass():
    f = _ground_field()
    total = f.total()
    # The box level, 0.3 m into the layer (its bottom at z = 0.7), over x 2.05..3.55 and
    # y 1.45..2.65 (off the grid's lines, so that no column centre lies on its faces).
    taken, pushed, depth = f.cut((2.05, 2.05, 0.7), np.eye(3), BOX, room=1e9)
    assert pushed == 0.0
    assert depth == pytest.approx(0.3)
    # 15 x 12 columns (those whose centres the box covers) 0.3 m deep.
    assert taken == pytest.approx(15 * 12 * 0.3 * f.kg_per_m, rel=1e-9)
    assert f.total() + taken == pytest.approx(total, rel=1e-12)
    assert f.surface(2.7, 2.0) == pytest.approx(0.7)
    assert f.surface(4.0, 2.0) == pytest.approx(1.0)


def test_a_shallower_cut_takes_less():
    takes = []
    for depth in (0.1, 0.2, 0.4):
        f = _ground_field()
        takes.append(f.cut((2.0, 2.0, 1.0 - depth), np.eye(3), BOX, room=1e9)[0])
    assert takes[0] < takes[1] < takes[2]
    assert takes[1] == pytest.approx(2 * takes[0], rel=1e-9)


def test_a_full_bucket_pushes_the_rest_aside_and_nothing_is_lost():
    f = _ground_field()
    total = f.total()
    taken, pushed, _ = f.cut((2.0, 2.0, 0.7), np.eye(3), BOX, room=100.0)
    assert taken == pytest.approx(100.0)
    assert pushed > 0.0
    assert f.total() + taken == pytest.approx(total, rel=1e-12)
    # The pushed soil lies on the ring around the cut: higher than the untouched layer there.
    assert f.surface(1.9, 2.0) > 1.0 and f.surface(3.6, 2.0) > 1.0
    assert f.surface(5.0, 3.5) == pytest.approx(1.0)


def test_a_bucket_moving_back_first_displaces_rather_than_scoops():
    f = _ground_field()
    total = f.total()
    taken, pushed, _ = f.cut((2.0, 2.0, 0.7), np.eye(3), BOX, room=1e9, scoop=0.0)
    assert taken == 0.0 and pushed > 0.0
    assert f.total() == pytest.approx(total, rel=1e-12)


def test_a_tilted_box_cuts_along_its_lower_envelope():
    """Pitched 30 deg (x towards -z), the box's lower surface dips with x: the columns at its far
    end are cut deeper than at its near end."""
    f = _ground_field()
    f.cut((2.0, 2.0, 1.0), _flat_rot(math.radians(30.0)), BOX, room=1e9)
    near, far = f.surface(2.1, 2.0), f.surface(3.2, 2.0)
    assert far < near < 1.0
    assert near == pytest.approx(1.0 - 0.1 * math.tan(math.radians(30.0)), abs=0.02)


def test_a_box_above_the_soil_cuts_nothing():
    f = _ground_field()
    assert f.cut((2.0, 2.0, 1.2), np.eye(3), BOX, room=1e9) == (0.0, 0.0, 0.0)
    assert f.cut((20.0, 2.0, 0.5), np.eye(3), BOX, room=1e9) == (0.0, 0.0, 0.0)


def test_the_earthmoving_force_grows_with_the_square_of_the_depth():
    cfg = SoilConfig()
    f1, f2 = earthmoving_force(0.2, 1.2, cfg), earthmoving_force(0.4, 1.2, cfg)
    assert f2 == pytest.approx(4.0 * f1)
    assert f1 == pytest.approx(1.2 * 1600.0 * 9.81 * 0.04 * cfg.n_gamma)
    assert earthmoving_force(0.0, 1.2, cfg) == 0.0
    assert earthmoving_force(-0.1, 1.2, cfg) == 0.0
