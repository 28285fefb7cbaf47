"""Tests of the on-disk primitive library (plain pytest, no ROS)."""

import json
import os

from excavator_dmp_planner.demo import synthetic_loading_demo
from excavator_dmp_planner.dmp import DMP
from excavator_dmp_planner.library import (
    FORMAT_VERSION, load_library, load_primitive, REQUIRED_FIELDS, save_primitive,
    validate_name)
import numpy as np
import pytest


@pytest.fixture(scope='module')
def primitive():
    demos = [synthetic_loading_demo(),
             synthetic_loading_demo(goal=(1.1, 6.1, 4.4, 1.05), duration=3.8,
                                    noise_std=0.002, seed=3)]
    return DMP.fit(demos)


def test_round_trip_gives_identical_plans(tmp_path, primitive):
    path = save_primitive(tmp_path, 'load_truck_left', primitive,
                          sources=['bags/run1.mcap', 'bags/run2.mcap'],
                          metadata={'operator': 'A', 'bucket': 2})
    assert path == tmp_path / 'load_truck_left.json'
    library, errors = load_library(tmp_path)
    assert errors == []
    loaded = library['load_truck_left']
    for goal, start in [(primitive.g, primitive.x0), ((0.5, 5.5, 4.8, 0.9), (5, 1, 1.5, 2.4))]:
        a = primitive.plan(start, goal)
        b = loaded.plan(start, goal)
        np.testing.assert_array_equal(a.pos, b.pos)
        np.testing.assert_array_equal(a.vel, b.vel)
    for name in ('weights', 'centers', 'widths', 'x0', 'g', 'fit_rms'):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(primitive, name))
    assert (loaded.K, loaded.D, loaded.alpha, loaded.tau) == (
        primitive.K, primitive.D, primitive.alpha, primitive.tau)
    assert loaded.dims == primitive.dims and loaded.n_samples == primitive.n_samples
    assert len(loaded.demo_gs) == 2
    np.testing.assert_array_equal(loaded.demo_gs[1], primitive.demo_gs[1])
    assert loaded.name == 'load_truck_left'
    assert loaded.info['sources'] == ['bags/run1.mcap', 'bags/run2.mcap']
    assert loaded.info['metadata'] == {'operator': 'A', 'bucket': 2}
    assert loaded.info['created'].endswith('+00:00')


def test_file_is_readable_json_with_all_fields(tmp_path, primitive):
    path = save_primitive(tmp_path, 'dump', primitive)
    content = json.loads(path.read_text())
    assert set(REQUIRED_FIELDS) <= set(content)
    assert content['format_version'] == FORMAT_VERSION == 1
    assert content['dims'] == ['x', 'y', 'z', 'q']
    assert len(content['weights']) == 4 and len(content['weights'][0]) == 50
    # One weight row per line keeps diffs of learned primitives reviewable.
    assert len(path.read_text().splitlines()) < 40


def test_save_is_atomic_and_overwrites(tmp_path, primitive):
    save_primitive(tmp_path, 'swing', primitive, metadata={'v': 1})
    save_primitive(tmp_path, 'swing', primitive, metadata={'v': 2})
    assert sorted(os.listdir(tmp_path)) == ['swing.json']
    assert load_primitive(tmp_path / 'swing.json').info['metadata'] == {'v': 2}


def test_bad_files_are_skipped_with_errors_naming_them(tmp_path, primitive):
    good = save_primitive(tmp_path, 'good', primitive)
    content = json.loads(good.read_text())
    (tmp_path / 'corrupt.json').write_text(good.read_text()[:300])
    future = {**content, 'name': 'future', 'format_version': 2}
    (tmp_path / 'future.json').write_text(json.dumps(future))
    missing = {k: v for k, v in content.items() if k != 'widths'}
    missing['name'] = 'missing'
    (tmp_path / 'missing.json').write_text(json.dumps(missing))
    nan = {**content, 'name': 'nan_weights'}
    nan['weights'] = [row[:] for row in content['weights']]
    nan['weights'][1][7] = float('nan')
    (tmp_path / 'nan_weights.json').write_text(json.dumps(nan))
    (tmp_path / 'renamed.json').write_text(good.read_text())
    (tmp_path / 'bad-name.json').write_text(good.read_text())
    library, errors = load_library(tmp_path)
    assert list(library) == ['good']
    assert len(errors) == 6
    by_file = {name: [e for e in errors if f'{name}.json' in e]
               for name in ('corrupt', 'future', 'missing', 'nan_weights', 'renamed',
                            'bad-name')}
    assert all(len(found) == 1 for found in by_file.values()), errors
    assert 'not valid JSON' in by_file['corrupt'][0]
    assert 'unsupported format_version 2' in by_file['future'][0]
    assert 'missing field(s) widths' in by_file['missing'][0]
    assert 'weights contains NaN' in by_file['nan_weights'][0]
    assert 'does not match the file name' in by_file['renamed'][0]
    assert 'not a valid primitive name' in by_file['bad-name'][0]


def test_wrong_shapes_are_reported(tmp_path, primitive):
    good = save_primitive(tmp_path, 'good', primitive)
    content = json.loads(good.read_text())
    broken = {**content, 'name': 'short_g', 'g': [1.0, 2.0]}
    (tmp_path / 'short_g.json').write_text(json.dumps(broken))
    library, errors = load_library(tmp_path)
    assert list(library) == ['good']
    assert len(errors) == 1 and 'short_g.json' in errors[0] and 'shape (4,)' in errors[0]


@pytest.mark.parametrize('name', ['../evil', 'a/b', '', '1abc', 'a' * 65, 'with.dot',
                                  'white space', '_hidden', None, 'ümlaut'])
def test_invalid_names_are_refused(tmp_path, primitive, name):
    with pytest.raises(ValueError, match='invalid primitive name'):
        save_primitive(tmp_path, name, primitive)
    with pytest.raises(ValueError, match='invalid primitive name'):
        validate_name(name)
    assert os.listdir(tmp_path) == []


def test_valid_names_are_accepted():
    for name in ('a', 'Load_Truck_2', 'x' * 64):
        assert validate_name(name) == name


def test_unserialisable_metadata_is_refused(tmp_path, primitive):
    with pytest.raises(ValueError, match='JSON-serialisable'):
        save_primitive(tmp_path, 'meta', primitive, metadata={'when': object()})
    assert os.listdir(tmp_path) == []


def test_missing_directory_is_an_error_not_an_exception(tmp_path):
    library, errors = load_library(tmp_path / 'nope')
    assert library == {} and len(errors) == 1 and 'does not exist' in errors[0]
