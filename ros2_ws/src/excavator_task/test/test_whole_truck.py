"""The whole truck's choices as pure units: the dump spot, the entry of a cut, the fill, full."""
import math

from excavator_task.whole_truck import (choose_dump_spot, choose_entries, choose_entry, dump_goal,
                                        DumpConfig,
                                        EntryConfig, fill_for_pass, fill_request, MapState,
                                        tip_to_pivot, truck_full)
import numpy as np
import pytest

BED = dict(x0=-2.5, y0=-1.05, resolution=0.2)   # 26 x 11 cells, the bed's inside


def _bed(heights) -> MapState:
    return MapState(0.0, 'truck', heights=np.asarray(heights, dtype=float), **BED)


def _empty_bed() -> MapState:
    return _bed(np.zeros((11, 26)))


def test_an_empty_bed_takes_its_first_bucket_at_its_centre():
    dx, dy, why = choose_dump_spot(_empty_bed())
    assert (dx, dy) == (0.0, 0.0), why


def test_the_next_bucket_goes_where_the_load_is_lowest_and_keeps_it_centred():
    bed = _empty_bed()
    gx, gy = bed.centres()
    # A heap 0.5 m high at the centre: the next goes beside it, not on it.
    bed.heights[:] = np.maximum(0.5 - 0.5 * np.hypot(gx, gy), 0.0)
    dx, _, why = choose_dump_spot(bed)
    assert abs(dx) >= 0.8, why
    # A heap towards the tailgate (-x): the next goes to the other side, to centre the load.
    bed.heights[:] = np.maximum(0.5 - 0.5 * np.hypot(gx + 1.2, gy), 0.0)
    dx, _, why = choose_dump_spot(bed)
    assert dx > 0.5, why


def test_a_spot_filled_near_the_walls_top_is_not_used():
    bed = _empty_bed()
    gx, _ = bed.centres()
    bed.heights[:] = np.where(gx < 1.0, 0.9, 0.0)   # 0.9 m everywhere but the front end
    dx, _, why = choose_dump_spot(bed, DumpConfig(heap_height=0.45, wall_height=1.05))
    assert dx >= 1.0, why
    bed.heights[:] = 0.9
    dx, dy, why = choose_dump_spot(bed)
    assert (dx, dy) == (0.0, 0.0) and 'walls' in why


def test_the_dumps_remembered_count_where_the_map_misses_their_heap():
    """Seen in a run: the bed map showed 0.1 m where five buckets had gone, at the tailgate
    end, and every next bucket went there too (the load's centre ended 0.54 m off). With the
    task's own record of its dumps the heap is there, and the next bucket goes elsewhere."""
    bed = _empty_bed()
    tail = [(-1.6, 0.0, 1300.0)] * 3
    assert choose_dump_spot(bed)[0] == 0.0                      # blind: the centre
    dx, _, why = choose_dump_spot(bed, dumped=tail)
    assert dx > 0.5, why                                       # away from the tailgate's heap
    assert 'm high there' in why
    # What the map sees counts where it is higher than the record.
    gx, gy = bed.centres()
    bed.heights[:] = np.where(gx > 0.5, 0.8, 0.0)
    dx, _, why = choose_dump_spot(bed, dumped=tail)
    assert -1.0 < dx < 0.5, why


def test_a_spot_excluded_is_not_chosen_and_the_next_best_is():
    bed = _empty_bed()
    assert choose_dump_spot(bed)[:2] == (0.0, 0.0)
    dx, dy, why = choose_dump_spot(bed, exclude=[(0.0, 0.0)])
    cfg = DumpConfig()
    nearest = min(abs(x) for x in cfg.x_spots if x != 0.0)
    assert (dx, dy) != (0.0, 0.0) and abs(dx) == nearest, why
    every = [(x, y) for x in cfg.x_spots for y in cfg.y_spots]
    assert 'every spot' in choose_dump_spot(bed, exclude=every)[2]


def test_an_unseen_bed_dumps_at_its_centre():
    assert choose_dump_spot(None)[:2] == (0.0, 0.0)
    assert choose_dump_spot(_bed(np.full((11, 26), np.nan)))[:2] == (0.0, 0.0)


def test_the_dump_goal_moves_along_the_truck():
    g = dump_goal([1.0, 6.0, 4.7, 0.6], math.pi / 2, 1.0, 0.0)
    np.testing.assert_allclose(g, [1.0, 7.0, 4.7, 0.6], atol=1e-12)


def _pile_map(centre=(9.5, -1.5), top=1.8, slope=math.tan(math.radians(30.0)), radius=0.0):
    x0, y0, res = 3.1, -7.9, 0.2
    xs, ys = x0 + res * np.arange(60), y0 + res * np.arange(70)
    gx, gy = np.meshgrid(xs, ys)
    h = np.clip(top - slope * np.maximum(np.hypot(gx - centre[0], gy - centre[1]) - radius,
                                         0.0), 0.0, top)
    return MapState(0.0, 'base_link', x0, y0, res, h)


def test_the_entry_is_on_the_face_of_the_pile_towards_the_machine():
    pile = _pile_map()
    choice = choose_entry(pile)
    assert choice is not None
    fx, fy = choice.face_xy
    # On the near face: between the machine and the pile's centre, face_height high.
    assert math.hypot(fx, fy) < math.hypot(9.5, -1.5)
    cfg = EntryConfig()
    assert cfg.face_height <= choice.face_height < cfg.face_height + 0.3
    # The entry puts the tip entry_height above the face, teeth down.
    expected = tip_to_pivot(choice.angle, math.hypot(fx, fy), choice.face_height +
                            cfg.entry_height, cfg.entry_pitch)
    np.testing.assert_allclose(choice.entry, expected)
    assert choice.corridor_kg > 500.0


def test_the_entry_moves_to_where_the_face_holds_more():
    pile = _pile_map()
    gx, gy = pile.centres()
    # Dig a trench into the face where the first choice was: the next cut goes elsewhere.
    first = choose_entry(pile)
    a = first.angle
    across = -gx * math.sin(a) + gy * math.cos(a)
    pile.heights[np.abs(across) < 0.8] *= 0.3
    second = choose_entry(pile)
    assert second is not None and abs(second.angle - first.angle) > math.radians(4.0)


def test_the_best_few_entries_are_on_distinct_rays_the_fullest_first():
    pile = _pile_map()
    cfg = EntryConfig()
    few = choose_entries(pile, count=3)
    assert len(few) == 3
    assert few[0].angle == choose_entry(pile).angle
    high = [d.face_height >= cfg.face_height for d in few]
    assert high[0] and high == sorted(high, reverse=True)   # the high faces first
    kg = [d.corridor_kg for d in few if d.face_height >= cfg.face_height]
    assert kg == sorted(kg, reverse=True)                    # of them, the most soil first
    assert all(d.face_height >= cfg.low_face_height for d in few)
    for i in range(3):
        for j in range(i):   # a bucket's width apart at the farthest reach: distinct cuts
            assert abs(few[i].angle - few[j].angle) * cfg.r_max >= cfg.width - 1e-9
    assert choose_entries(_pile_map(top=0.3), count=3) == []


def test_a_pile_worked_down_below_the_face_height_is_entered_lower():
    cfg = EntryConfig()
    low = _pile_map(top=0.5 * (cfg.face_height + cfg.low_face_height), radius=2.0)
    choice = choose_entry(low)
    assert choice is not None and cfg.low_face_height <= choice.face_height < cfg.face_height


def test_no_face_within_reach_gives_no_entry():
    assert choose_entry(_pile_map(top=0.3)) is None
    far = _pile_map(centre=(14.5, -1.5))
    assert choose_entry(far) is None   # its face beyond r_max
    unseen = _pile_map()
    unseen.heights[:] = np.nan
    assert choose_entry(unseen) is None


def test_the_fill_is_a_full_bucket_or_what_is_left():
    assert fill_for_pass(0.0, 15000.0, 1600.0) == 1600.0
    assert fill_for_pass(14000.0, 15000.0, 1600.0) == pytest.approx(1000.0)
    assert fill_for_pass(14900.0, 15000.0, 1600.0) == pytest.approx(0.35 * 1600.0)


def test_the_cut_asks_for_more_when_the_last_cuts_took_less_than_predicted():
    assert fill_request(1600.0, [], 2240.0) == (1600.0, '')      # nothing learnt yet
    ask, why = fill_request(1600.0, [], 2240.0, prior=0.8)        # ... but a prior
    assert ask == pytest.approx(2000.0) and 'none weighed yet' in why
    assert fill_request(1600.0, [1.0], 2240.0, prior=0.8)[0] == pytest.approx(1600.0)
    ask, why = fill_request(1600.0, [0.8, 0.75, math.nan, 0.85], 2240.0)
    assert ask == pytest.approx(1600.0 / 0.8) and '0.80 of their predictions' in why
    assert fill_request(1600.0, [0.5], 2240.0)[0] == 2240.0       # at most
    assert fill_request(800.0, [1.25], 2240.0)[0] == pytest.approx(640.0)   # rich: less


def test_the_truck_is_full_near_its_target():
    assert not truck_full(13000.0, 15000.0, 1600.0)
    assert truck_full(14600.0, 15000.0, 1600.0)     # within 3 %
    assert truck_full(14500.0, 15000.0, 1600.0)     # 500 kg left: less than a useful bucket
    assert not truck_full(14300.0, 15000.0, 1600.0)  # 700 kg: one more, smaller cut
    assert not truck_full(14000.0, 15000.0, 1600.0)
