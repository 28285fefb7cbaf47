"""The whole trucks' evaluation (excavator_bringup.evaluate_trucks): the poses from a seed, piles
clear of the trucks and in front on the other side, the criteria, and a report that keeps a
truck whose run left no summary."""
import json
import math

from excavator_bringup import evaluate_trucks as et
import numpy as np
import pytest


def test_the_same_seed_draws_the_same_poses_and_another_seed_others():
    assert et.draw_poses(10, 3) == et.draw_poses(10, 3)
    assert et.draw_poses(10, 3) != et.draw_poses(10, 4)


@pytest.mark.parametrize('seed', [0, 1, 2, 7, 2026])
def test_every_pile_stands_in_front_away_from_the_truck_and_clear_of_it(seed):
    for truck, pile in et.draw_poses(20, seed):
        r = math.hypot(*pile)
        bearing = math.degrees(math.atan2(pile[1], pile[0]))
        assert et.PILE_RADIUS[0] <= r <= et.PILE_RADIUS[1]
        assert et.PILE_BEARING[0] <= abs(bearing) <= et.PILE_BEARING[1]
        assert np.sign(bearing) == -np.sign(truck[1]), (truck, pile)
        assert et.pile_clear_of_truck(pile, truck)


def test_a_pile_over_the_truck_is_not_clear():
    assert not et.pile_clear_of_truck((1.0, 6.0), (1.0, 6.0, 0.0))
    # The foot 3.6 m + 0.5 m from the centre: just clear of the footprint's long side at y 4.8.
    assert et.pile_clear_of_truck((1.0, 0.69), (1.0, 6.0, 0.0))
    assert not et.pile_clear_of_truck((1.0, 0.9), (1.0, 6.0, 0.0))


def test_the_pile_and_truck_sizes_are_the_simulators():
    """The copies here (no simulator import in the evaluation) agree with excavator_sim's."""
    from excavator_sim.scene import TRUCK_FOOTPRINT
    from excavator_sim.soil import make_pile, SoilConfig
    assert tuple(map(tuple, et.TRUCK_FOOTPRINT)) == tuple(map(tuple, TRUCK_FOOTPRINT))
    cfg = SoilConfig(pile_xy=(0.0, 0.0))
    field = make_pile(cfg)
    gx, gy = np.meshgrid(field.xs, field.ys)
    foot = float(np.hypot(gx, gy)[field.mass > 0.0].max())
    assert foot <= et.PILE_FOOT <= foot + 0.2, foot


def _row(**kw):
    row = {'result': 'SUCCESS', 'passes': 10, 'truck_payload_kg': 14800.0,
           'rated_payload_kg': 15000.0, 'spilled_kg': 100.0, 'dug_kg': 15500.0,
           'load_centre_offset_m': 0.2, 'contacts': 0, 'cycle_time_median_s': 16.0,
           'productivity_t_per_h': 250.0, 'fill_factors': [0.9, 0.95], 'wall_time_s': 400.0}
    row.update(kw)
    return row


def test_the_criteria_judge_each_figure():
    assert all(et.criteria(_row(), 11).values())
    got = et.criteria(_row(truck_payload_kg=13000.0, passes=12, spilled_kg=400.0,
                           load_centre_offset_m=0.35, contacts=2), 11)
    assert not any(got.values()), got
    assert et.criteria(_row(truck_payload_kg=15800.0), 11)['filled 95 to 105 %'] is False
    missing = et.criteria({'result': 'ERROR'}, 11)
    assert all(v is None for v in missing.values()), missing


def test_a_truck_without_a_summary_is_reported_with_where_to_look(tmp_path):
    poses = et.draw_poses(2, 5)
    (tmp_path / 'truck_0').mkdir()
    (tmp_path / 'truck_0' / 'summary.json').write_text(json.dumps(_row()))
    rows = [et.read_truck(tmp_path, i, p) for i, p in enumerate(poses)]
    assert rows[0]['result'] == 'SUCCESS' and rows[0]['pile_xy'] == list(poses[0][1])
    assert rows[1]['result'] == 'ERROR' and 'truck_1' in rows[1]['reasons'][0]
    text, data = et.report(rows, 5)
    assert 'Success: 1/2' in text and 'truck 1: no summary' in text
    assert data['most_passes'] == 11
    assert data['criteria']['no contact'] == [True, None]
    rc = et.main(['report', '--n', '2', '--seed', '5', '--out', str(tmp_path)])
    assert rc == 1   # a truck without a result is an error of the run, not a failed truck
    assert json.loads((tmp_path / 'evaluation.json').read_text())['trucks'][1]['result'] == \
        'ERROR'


def test_poses_prints_one_line_a_truck(capsys):
    assert et.main(['poses', '--n', '3', '--seed', '9']) == 0
    lines = capsys.readouterr().out.split('\n')[:3]
    for i, (line, (truck, pile)) in enumerate(zip(lines, et.draw_poses(3, 9))):
        values = [float(v) for v in line.split()]
        assert values[0] == i
        assert np.allclose(values[1:], list(truck) + list(pile), atol=1e-4)
