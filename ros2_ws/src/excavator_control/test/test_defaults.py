"""Tests of the parameter defaults read from config/control.yaml (no ROS)."""
from pathlib import Path

from excavator_control.defaults import config_path, Defaults
import pytest
import yaml

SOURCE = Path(__file__).resolve().parents[1] / 'config' / 'control.yaml'


def test_the_installed_yaml_is_the_package_one():
    path = config_path()
    assert path.name == 'control.yaml' and path.is_file()
    assert yaml.safe_load(path.read_text()) == yaml.safe_load(SOURCE.read_text())


def test_typed_reads_of_the_shipped_values():
    d = Defaults('joint_controller', SOURCE)
    assert d.numbers('kp', 4) == [4.0e6, 1.2e7, 6.0e6, 8.0e5]
    assert d.number('payload_kg') == 1600.0
    assert d.strings('joint_names') == ['swing_joint', 'boom_joint', 'stick_joint',
                                        'bucket_joint']
    f = Defaults('trajectory_follower', SOURCE)
    assert f.string('frame_id') == 'base_link' and f.number('status_rate') == 10.0
    # use_sim_time is set for every node (/**), not per node, so -p use_sim_time:=false wins.
    data = yaml.safe_load(SOURCE.read_text())
    assert data['/**']['ros__parameters'] == {'use_sim_time': True}
    assert 'use_sim_time' not in d.values and 'use_sim_time' not in f.values


def _write(tmp_path, text: str) -> Path:
    path = tmp_path / 'control.yaml'
    path.write_text(text)
    return path


def test_an_integer_is_a_number_and_bad_values_are_named(tmp_path):
    path = _write(tmp_path, 'n:\n  ros__parameters:\n    a: 3\n    b: [1, 2.5]\n    c: yes\n'
                  '    d: [1.0, x]\n    e: .nan\n')
    d = Defaults('n', path)
    assert d.number('a') == 3.0 and isinstance(d.number('a'), float)
    assert d.numbers('b') == [1.0, 2.5]
    for read, name, words in ((d.number, 'c', 'a finite number'),
                              (d.numbers, 'd', 'finite numbers'),
                              (d.number, 'e', 'a finite number'),
                              (d.string, 'a', 'a string')):
        with pytest.raises(ValueError, match=words) as err:
            read(name)
        assert f'n.{name}' in str(err.value) and str(path) in str(err.value)
    with pytest.raises(ValueError, match='4 finite numbers'):
        d.numbers('b', 4)
    with pytest.raises(ValueError, match='no default for n.zz'):
        d.number('zz')


def test_a_missing_section_or_file_is_named(tmp_path):
    path = _write(tmp_path, 'other:\n  ros__parameters:\n    a: 1\n')
    with pytest.raises(ValueError, match='no n: ros__parameters'):
        Defaults('n', path)
    with pytest.raises(ValueError, match='cannot read'):
        Defaults('n', tmp_path / 'missing.yaml')
