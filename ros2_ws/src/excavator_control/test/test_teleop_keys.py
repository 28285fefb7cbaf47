"""Tests of the keyboard teleop's logic: key map, held keys, speed scale, status line."""
from excavator_control.teleop_keys import AXES, HELP, KeyboardTeleop, KEYS, status_line
import numpy as np
import pytest


def test_every_key_drives_one_axis_with_its_sign_in_both_modes():
    for mode in ('joint', 'task'):
        seen = set()
        for key, (slot, direction) in KEYS.items():
            keys = KeyboardTeleop(mode, scale=0.5)
            keys.handle(key, 0.0)
            v = keys.velocity(0.1)
            axis = AXES[mode][slot]
            assert np.count_nonzero(v) == 1
            assert v[axis.index] == pytest.approx(direction * axis.sign * axis.full * 0.5)
            seen.add(axis.index)
        assert seen == {0, 1, 2, 3}


def test_joint_mode_directions_are_the_named_motions():
    keys = KeyboardTeleop('joint', scale=1.0)
    keys.handle('w', 0.0)
    assert keys.velocity(0.0)[1] < 0.0        # boom up: a negative boom rate
    keys.handle('j', 0.0)
    assert keys.velocity(0.0)[3] > 0.0        # bucket curl
    keys = KeyboardTeleop('task', scale=1.0)
    keys.handle('w', 0.0)
    assert keys.velocity(0.0)[2] > 0.0        # z up
    assert 'z+ up' in keys.describe(0.0)


def test_a_key_drives_while_repeated_and_stops_hold_after_the_last_repeat():
    keys = KeyboardTeleop('joint', hold=0.6)
    for t in np.arange(0.0, 2.0, 0.04):      # auto-repeat
        keys.handle('a', t)
        assert keys.moving(t + 0.01)
    assert keys.moving(1.96 + 0.59)
    assert not keys.moving(1.96 + 0.61)
    assert np.all(keys.velocity(3.0) == 0.0)


def test_the_opposite_key_replaces_and_space_stops_all():
    keys = KeyboardTeleop('joint', scale=0.5)
    keys.handle('a', 0.0)
    keys.handle('w', 0.0)
    keys.handle('d', 0.1)
    v = keys.velocity(0.2)
    assert v[0] == pytest.approx(-0.5) and v[1] != 0.0
    keys.handle(' ', 0.3)
    assert not keys.moving(0.3) and keys.describe(0.3) == 'at rest'


def test_mode_switch_stops_and_changes_the_meaning_of_the_keys():
    keys = KeyboardTeleop('joint')
    keys.handle('a', 0.0)
    keys.handle('m', 0.1)
    assert keys.mode == 'task' and not keys.moving(0.1)
    keys.handle('a', 0.2)
    assert keys.velocity(0.2)[1] > 0.0        # y+ in task mode
    keys.handle('m', 0.3)
    assert keys.mode == 'joint'


@pytest.mark.parametrize('presses, scale', [
    ('+', 0.4), ('++++++++++', 1.0), ('-', 0.2), ('-----', 0.1), ('7', 0.7), ('0', 1.0),
    ('1+', 0.2)])
def test_speed_scale_keys(presses, scale):
    keys = KeyboardTeleop('joint', scale=0.3)
    for key in presses:
        keys.handle(key, 0.0)
    assert keys.scale == pytest.approx(scale)


@pytest.mark.parametrize('key, action', [
    ('e', 'estop'), ('r', 'release'), ('q', 'quit'), ('\x03', 'quit'), ('h', 'help'),
    ('?', 'help'), ('x', None), ('a', None)])
def test_action_keys(key, action):
    assert KeyboardTeleop().handle(key, 0.0) == action


def test_the_emergency_stop_key_also_drops_the_held_keys():
    keys = KeyboardTeleop()
    keys.handle('a', 0.0)
    assert keys.handle('e', 0.1) == 'estop'
    assert not keys.moving(0.1)


def test_bad_settings_are_refused():
    for kwargs in ({'mode': 'cartesian'}, {'scale': 0.0}, {'scale': 1.5}, {'hold': 0.0}):
        with pytest.raises(ValueError):
            KeyboardTeleop(**kwargs)


def test_the_status_line_shows_command_joints_task_and_control():
    keys = KeyboardTeleop('task', scale=0.5)
    keys.handle('w', 0.0)
    line = status_line(keys, 0.1, [0.0, -0.6, 1.5, 2.2], [7.007, 0.0, 2.947, 3.1], 'teleop',
                       'note')
    for words in ('task   50 %', 'z+ up 0.50 m/s', '+0.000 -0.600 +1.500 +2.200 rad',
                  'pivot +7.01 +0.00 +2.95 m q 3.10 rad', 'control: teleop', 'note'):
        assert words in line, line
    assert 'no joint states' in status_line(keys, 0.1, None, None, '')
    short = status_line(keys, 0.1, None, None, 'holding', width=30)
    assert len(short) == 30 and short.endswith('>')


def test_the_help_names_every_key():
    for words in ('a / d', 'w / s', 'i / k', 'j / l', 'EMERGENCY STOP', 'speed scale', 'quit'):
        assert words in HELP
