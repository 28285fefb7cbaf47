"""The fault suite's core (faults.py): moments, hold figures, judgement, restarts, table."""
import math

from excavator_bringup import faults as F
import numpy as np
import pytest


def test_faults_are_parsed_and_unknown_ones_refused():
    assert F.parse_faults('control_kill, laser_nan') == ['control_kill', 'laser_nan']
    with pytest.raises(ValueError, match='unknown faults'):
        F.parse_faults('control_kill,smoke')
    assert set(F.DEFAULT_FAULTS) <= set(F.FAULTS)


def test_moments_are_drawn_from_the_seed_inside_the_swing():
    a = F.draw_moments(np.random.default_rng(3), ['control_kill', 'laser_nan'], 4)
    b = F.draw_moments(np.random.default_rng(3), ['control_kill', 'laser_nan'], 4)
    assert a == b and len(a) == 8 and [f for f, _ in a[:4]] == ['control_kill'] * 4
    assert all(0.15 <= m <= 0.85 for _, m in a)


def test_the_payload_counts_every_particle_once():
    assert F.payload_ok(100, 60, 30, 5, 5)
    assert not F.payload_ok(100, 60, 30, 5, 4) and not F.payload_ok(0, 0, 0, 0, 0)


def test_hold_figures_from_the_rest_after_the_fault():
    t = np.arange(0.0, 3.0, 0.01)
    x = np.where(t < 1.2, t, 1.2)                    # moving until 1.2 s, then still
    x = x + np.where(t > 2.0, 0.03, 0.0)             # a 3 cm sag at 2 s while held
    pivots = np.column_stack([x, np.zeros_like(t), np.zeros_like(t)])
    speeds = np.where(t < 1.2, 0.5, 0.0)
    h = F.hold_figures(t, pivots, speeds, 1.0, 2.5, 0.01)
    assert h['t_rest'] == pytest.approx(1.2)
    assert h['stop'] == pytest.approx(0.2, abs=0.011)
    assert h['hold'] == pytest.approx(0.03)
    assert math.isnan(F.hold_figures(t, pivots, np.ones_like(t), 1.0, 2.5, 0.01)['hold'])


def row(**kw):
    r = F.Row('control_kill', 'control', 0.5, hold_distance=0.01, payload_ok=True,
              message='result: pass 1 of 1: control failed: no control/status', recovered=True)
    for k, v in kw.items():
        setattr(r, k, v)
    return F.judge(r, F.FAULTS[r.fault])


def test_every_criterion_fails_a_row():
    assert row().passed
    assert row(contacts=2).failures == ['2 contacts between the machine and the truck']
    assert not row(payload_ok=False).passed
    assert row(hold_distance=0.06).failures == ['the arm moved 6.0 cm while held (limit 5 cm)']
    assert row(hold_distance=0.06, goal_success=True).passed   # not stopped: nothing held
    assert not row(hold_distance=math.nan).passed
    assert row(message='result: the truck moved').failures == [
        'nothing named the failed part (control)']
    assert not row(recovered=False).passed


def test_restarts_are_read_from_the_supervisor_s_files(tmp_path):
    (tmp_path / 'control.restarts').write_text('2\n')
    (tmp_path / 'task.restarts').write_text('0\n')
    (tmp_path / 'bad.restarts').write_text('x')
    assert F.read_restarts(str(tmp_path)) == {'control': 2, 'task': 0}
    assert F.read_restarts(None) == {} and F.read_restarts(str(tmp_path / 'no')) == {}


def test_the_table_has_a_line_per_row():
    text = F.table([row(), row(contacts=1)], '# faults')
    lines = text.splitlines()
    assert lines[0] == '# faults' and len(lines) == 6
    assert lines[-2].endswith('| pass |') and 'FAIL (1 contacts' in lines[-1]
