"""The soil's height maps from clouds (no ROS): cells, quantiles, history, the bed's mass."""
import math

from excavator_perception.terrain import BedConfig, BedMap, GridSpec, PileMap, StampWatch, \
    TerrainMap, to_frame, WorkAreaConfig
import numpy as np
import pytest


def _cloud(x_range, y_range, z, step=0.05, noise=0.0, seed=0):
    xs = np.arange(x_range[0], x_range[1], step)
    ys = np.arange(y_range[0], y_range[1], step)
    gx, gy = np.meshgrid(xs, ys)
    zz = z(gx, gy) if callable(z) else np.full_like(gx, z)
    rng = np.random.default_rng(seed)
    return np.column_stack([gx.ravel(), gy.ravel(), zz.ravel() + rng.normal(0, noise, gx.size)])


def test_a_cloud_sets_the_cells_it_sees_and_leaves_the_others_unknown():
    m = TerrainMap(GridSpec.covering((0.0, 4.0), (0.0, 2.0), 0.2))
    assert m.spec.nx == 20 and m.spec.ny == 10
    n = m.update(_cloud((0.0, 2.0), (0.0, 2.0), 0.7), stamp=1.0)
    assert n == 100
    assert np.nanmax(np.abs(m.heights - 0.7)) < 1e-9
    assert np.isnan(m.heights[:, 12:]).all()
    assert m.seen_share() == pytest.approx(0.5)
    assert m.volume() == pytest.approx(0.7 * 2.0 * 2.0, rel=1e-6)


def test_a_transient_outlier_does_not_become_the_surface():
    """The median of the last three observations: a stream seen once passes."""
    m = TerrainMap(GridSpec.covering((0.0, 1.0), (0.0, 1.0), 0.2), history=3)
    m.update(_cloud((0.0, 1.0), (0.0, 1.0), 0.3), 1.0)
    m.update(_cloud((0.0, 1.0), (0.0, 1.0), 1.5), 2.0)   # soil falling through the view
    m.update(_cloud((0.0, 1.0), (0.0, 1.0), 0.35), 3.0)
    assert np.nanmax(m.heights) == pytest.approx(0.35)
    low = TerrainMap(GridSpec.covering((0.0, 1.0), (0.0, 1.0), 0.2), history=2, combine='min')
    low.update(_cloud((0.0, 1.0), (0.0, 1.0), 1.5), 1.0)
    low.update(_cloud((0.0, 1.0), (0.0, 1.0), 0.4), 2.0)
    assert np.nanmax(low.heights) == pytest.approx(0.4)


def test_reset_forgets_everything():
    m = TerrainMap(GridSpec.covering((0.0, 1.0), (0.0, 1.0), 0.2))
    m.update(_cloud((0.0, 1.0), (0.0, 1.0), 0.3), 1.0)
    m.reset()
    assert np.isnan(m.heights).all() and m.volume() == 0.0


def test_the_bed_map_measures_a_load_in_the_truck_frame():
    """A truck at (1, 6) turned 30 deg; a load 0.5 m deep over the rear half of its bed, seen
    as a cloud in base_link; the bed's walls' faces are in the cloud too and are not load."""
    truck = (1.0, 6.0, math.radians(30.0))
    cfg = BedConfig()
    local = _cloud((-2.6, 0.0), (-1.15, 1.15), cfg.floor + 0.5, noise=0.01)
    local = np.vstack([local, _cloud((0.0, 2.6), (-1.15, 1.15), cfg.floor)])
    # The walls' inner faces: vertical strips at y = +-1.15 up to 2.5 m.
    for y in (-1.15, 1.15):
        zs = np.arange(cfg.floor, cfg.wall_top, 0.05)
        xs = np.arange(-2.6, 2.6, 0.05)
        gx, gz = np.meshgrid(xs, zs)
        local = np.vstack([local, np.column_stack([gx.ravel(), np.full(gx.size, y),
                                                   gz.ravel()])])
    c, s = math.cos(truck[2]), math.sin(truck[2])
    world = np.column_stack([truck[0] + c * local[:, 0] - s * local[:, 1],
                             truck[1] + s * local[:, 0] + c * local[:, 1], local[:, 2]])
    np.testing.assert_allclose(to_frame(world, *truck), local, atol=1e-9)
    bed = BedMap(cfg)
    bed.update(world, truck, 1.0)
    expected = 0.5 * 2.6 * 2.3 * cfg.density   # kg
    assert bed.mass() == pytest.approx(expected, rel=0.08)
    assert np.nanmax(bed.map.heights) < 0.56   # the walls did not count
    # The load's centre: over the rear half, about 1.3 m from the bed's centre.
    assert bed.centre_offset() == pytest.approx(1.3, abs=0.15)


def test_unseen_cells_of_the_bed_are_filled_in_from_their_neighbours():
    bed = BedMap()
    cfg = bed.cfg
    cloud = _cloud((-2.4, 2.4), (-0.9, 0.9), cfg.floor + 0.3)
    hidden = (np.abs(cloud[:, 0]) < 0.6)   # the bucket hides the middle
    bed.update(cloud[~hidden], (0.0, 0.0, 0.0), 1.0)
    assert bed.map.seen_share() < 0.7
    # Filled in, the whole bed holds about 0.3 m (its cells at the walls too).
    assert bed.mass() == pytest.approx(0.3 * 5.2 * 2.2 * cfg.density, rel=0.1)


def test_a_heap_dumped_on_the_load_counts_as_soon_as_it_is_seen():
    """The boom's pair sees a part of the bed once or twice a pass: a heap dumped where the
    load was 0.3 m high counts at its first sight, not a pass later."""
    bed = BedMap()
    cfg = bed.cfg
    bed.update(_cloud((-2.4, 2.4), (-0.9, 0.9), cfg.floor + 0.3), (0.0, 0.0, 0.0), 1.0)
    before = bed.mass()
    bed.update(_cloud((-0.6, 0.6), (-0.6, 0.6), cfg.floor + 0.8), (0.0, 0.0, 0.0), 2.0)
    heap = 0.5 * 1.4 * 1.4 * cfg.density   # 7 x 7 cells of 0.2 m, 0.5 m higher
    assert bed.mass() - before == pytest.approx(heap, rel=0.25)


def test_a_bed_barely_seen_is_not_filled_in_from_a_few_cells():
    """A few cells on a heap's top, filled in over the whole bed, would make a full truck of a
    heap: below min_seen_share only what was seen counts (a lower bound)."""
    bed = BedMap()
    cfg = bed.cfg
    top = _cloud((-0.3, 0.3), (-0.3, 0.3), cfg.floor + 1.0)   # 9 cells of a heap's top
    bed.update(top, (0.0, 0.0, 0.0), 1.0)
    assert 0.0 < bed.map.seen_share() < cfg.min_seen_share
    assert bed.mass() == pytest.approx(1.0 * 0.6 * 0.6 * cfg.density, rel=0.35)
    # Once enough of the bed is seen, the rest is filled in from it.
    bed.update(_cloud((-2.4, 0.4), (-0.9, 0.9), cfg.floor + 0.2), (0.0, 0.0, 0.0), 2.0)
    assert bed.map.seen_share() >= cfg.min_seen_share
    assert bed.mass() > 0.2 * 5.2 * 2.2 * cfg.density * 0.8


def test_a_reset_is_time_going_back_on_one_source_not_a_lagging_one():
    watch = StampWatch(jump=1.0)
    assert not watch.went_back('stereo', 10.0)
    assert not watch.went_back('boom_stereo', 8.5)     # a 1 Hz pair lags the 10 Hz one
    assert not watch.went_back('stereo', 10.1)
    assert not watch.went_back('boom_stereo', 9.5)
    assert watch.went_back('stereo', 0.2)              # the sim was reset
    assert not watch.went_back('boom_stereo', 0.1)     # everyone starts again from there
    assert not watch.went_back('stereo', 0.3)
    with pytest.raises(ValueError, match='jump'):
        StampWatch(jump=0.0)


def test_the_pile_map_leaves_the_truck_out():
    pile = PileMap()
    cloud = _cloud((5.0, 12.0), (-4.0, 4.0), lambda x, y: np.clip(1.8 - 0.58 * np.hypot(
        x - 9.5, y + 1.5), 0.0, 1.8), step=0.1)
    truck_pts = _cloud((5.0, 7.0), (4.0, 5.5), 2.0, step=0.1)   # the truck's bed, its top
    n = pile.update(np.vstack([cloud, truck_pts]), (6.0, 4.5, 0.0), 1.0)
    assert n > 1000
    assert pile.map.heights[np.isfinite(pile.map.heights)].max() == pytest.approx(1.8, abs=0.1)
    i, j, inside = pile.map.spec.cell(np.array([6.0]), np.array([5.0]))
    assert inside[0] and np.isnan(pile.map.heights[j[0], i[0]])   # the truck was left out


def _dug_pile():
    """A map that saw a block 1.5 m high over x 5 to 7 m, which has since been dug down to
    0.3 m where no cloud saw it; a cloud now sees the ground beyond, from a camera at 3 m."""
    pile = PileMap()
    for t in (0.5, 1.0):
        pile.update(_cloud((5.0, 7.0), (-1.0, 1.0), 1.5, step=0.1), None, t)
    beyond = _cloud((7.5, 10.0), (-0.6, 0.6), 0.0, step=0.1)
    return pile, beyond


def test_free_space_lowers_the_cells_that_rays_passed_under():
    """The cut's floor hidden behind its walls: rays to the ground beyond passed through where
    the map still has the soil that was dug out, so it is not there any more."""
    pile, beyond = _dug_pile()
    m = pile.map
    i, j, _ = m.spec.cell(np.array([6.6]), np.array([0.0]))
    assert m.heights[j[0], i[0]] == pytest.approx(1.5)
    pile.update(beyond, None, 2.0, origin=(0.0, 0.0, 3.0))
    # The ray from 3 m to the ground at 7.5 m passes 6.6 m at 0.36 m: lowered to about there.
    assert m.heights[j[0], i[0]] < 0.9
    assert pile.carved > 0
    # Cells beside the rays' fan keep their height, and cells never seen stay unknown.
    i, j, _ = m.spec.cell(np.array([5.9]), np.array([0.7]))
    assert m.heights[j[0], i[0]] == pytest.approx(1.5)
    assert np.isnan(m.heights[m.spec.cell(np.array([12.0]), np.array([0.0]))[1][0],
                              m.spec.cell(np.array([12.0]), np.array([0.0]))[0][0]])
    # The history went down too: one later cloud of the old height does not bring it back.
    i, j, _ = m.spec.cell(np.array([6.6]), np.array([0.0]))
    pile.update(_cloud((6.5, 6.7), (-0.1, 0.1), 1.5, step=0.05), None, 3.0)
    assert m.heights[j[0], i[0]] < 0.9


def test_free_space_needs_rays_well_under_the_surface_and_away_from_their_ends():
    pile, beyond = _dug_pile()
    m = pile.map
    before = m.heights.copy()
    # A ray that ends on the block (what a camera sees of it) lowers nothing: under the
    # surface only within the margin of its end.
    pile.update(_cloud((5.0, 7.0), (-1.0, 1.0), 1.5, step=0.1), None, 2.0,
                origin=(0.0, 0.0, 3.0))
    np.testing.assert_array_equal(m.heights, before)
    # One ray alone is not enough (min_rays 2): a stereo outlier does not dig the pile.
    pile.update(np.array([[8.0, 0.0, 0.0]]), None, 3.0, origin=(0.0, 0.0, 3.0), min_points=1)
    i, j, _ = m.spec.cell(np.array([6.6]), np.array([0.0]))
    assert m.heights[j[0], i[0]] == pytest.approx(1.5)
    # Off: nothing lowered.
    off = PileMap(WorkAreaConfig(carve_min_rays=0))
    off.update(_cloud((5.0, 7.0), (-1.0, 1.0), 1.5, step=0.1), None, 1.0)
    off.update(beyond, None, 2.0, origin=(0.0, 0.0, 3.0))
    assert off.map.heights[j[0], i[0]] == pytest.approx(1.5) and off.carved == 0


def _level_bucket(x: float, z: float) -> tuple:
    """The bucket frame at (x, 0, z) [m], mouth down (frame axes = base_link's: its box
    BUCKET_CUT_BOX spans x .. x + 1.57, y -0.6 .. 0.6, z .. z + 0.88)."""
    return np.array([x, 0.0, z]), np.eye(3)


def test_the_bucket_sweeps_the_soil_it_passed_through_out_of_the_map():
    """The cut just made, hidden from the sensors by the bucket itself: where the bucket's box
    went, the soil stands at most at the box's bottom."""
    pile, _ = _dug_pile()            # a block 1.5 m high over x 5 to 7, y -1 to 1
    m = pile.map
    before = m.heights.copy()
    # Above the block: nothing changes.
    assert pile.sweep(*_level_bucket(5.2, 1.6), 2.0) == 0
    np.testing.assert_array_equal(m.heights, before)
    # Into it, its bottom at 0.9 m: the cells under the box are lowered to 0.9 m.
    n = pile.sweep(*_level_bucket(5.2, 0.9), 3.0)
    assert n > 0 and pile.swept == n
    i, j, _ = m.spec.cell(np.array([5.6, 6.4]), np.array([0.0, 0.4]))
    np.testing.assert_allclose(m.heights[j, i], 0.9, atol=1e-9)
    # Not beside it (y 0.7 is outside the box's +-0.6), and cells never seen stay unknown.
    i, j, _ = m.spec.cell(np.array([6.0]), np.array([0.7]))
    assert m.heights[j[0], i[0]] == pytest.approx(1.5)
    i, j, _ = m.spec.cell(np.array([5.4, 6.6]), np.array([-1.4, 1.4]))
    assert np.isnan(m.heights[j, i]).all()
    # Buried deeper than its height (its top under the surface): still its bottom, since soil
    # over the box falls into the space.
    pile.sweep(*_level_bucket(5.2, 0.2), 4.0)
    i, j, _ = m.spec.cell(np.array([6.0]), np.array([0.0]))
    assert m.heights[j[0], i[0]] == pytest.approx(0.2)
    # The history went down too: one later cloud of the old height does not bring it back.
    pile.update(_cloud((5.9, 6.1), (-0.1, 0.1), 1.5, step=0.05), None, 5.0)
    assert m.heights[j[0], i[0]] == pytest.approx(0.2)


def test_a_tilted_bucket_lowers_each_cell_to_where_its_line_enters_the_box():
    m = TerrainMap(GridSpec.covering((0.0, 4.0), (-1.0, 1.0), 0.2))
    m.update(_cloud((0.0, 4.0), (-1.0, 1.0), 1.0), 1.0)
    # The box turned 30 deg about y (x down toward +x): its bottom face falls along x.
    a = math.radians(30.0)
    rot = np.array([[math.cos(a), 0.0, math.sin(a)], [0.0, 1.0, 0.0],
                    [-math.sin(a), 0.0, math.cos(a)]])
    centre = np.array([1.0, 0.0, 1.2])
    assert m.sweep(centre, rot, ((0.02, 1.57), (-0.6, 0.6), (0.0, 0.88)), 2.0) > 0
    for x in (1.3, 1.5, 2.1):
        i, j, _ = m.spec.cell(np.array([x]), np.array([0.0]))
        bottom = centre[2] - math.tan(a) * (m.spec.x0 + i[0] * m.spec.resolution - centre[0])
        assert m.heights[j[0], i[0]] == pytest.approx(min(1.0, bottom), abs=1e-9)


def test_the_bucket_sweep_can_be_turned_off():
    pile = PileMap(WorkAreaConfig(bucket_sweep=False))
    pile.update(_cloud((5.0, 7.0), (-1.0, 1.0), 1.5, step=0.1), None, 1.0)
    assert pile.sweep(*_level_bucket(5.2, 0.9), 2.0) == 0 and pile.swept == 0
    assert np.nanmin(pile.map.heights) == pytest.approx(1.5)
