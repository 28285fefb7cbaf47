"""Evaluations over several workers (excavator_bringup.shares): the shares cover every load
once, the trucks do not depend on the number of workers, and the merge refuses gaps."""
import json

from excavator_bringup.evaluate import random_truck
from excavator_bringup.shares import merge, mine, parse_share, read_worker
import numpy as np
import pytest


@pytest.mark.parametrize('workers', [1, 2, 3, 7])
def test_every_load_is_run_once_with_the_same_truck(workers):
    n, seed = 20, 2026

    def trucks(share):
        rng = np.random.default_rng(seed)
        out = {}
        for i in range(n):
            truck = random_truck(rng)
            if mine(i, share):
                out[i] = truck
        return out
    whole = trucks((1, 0))
    parts = [trucks((workers, w)) for w in range(workers)]
    assert sorted(i for p in parts for i in p) == list(range(n))
    for p in parts:
        assert all(p[i] == whole[i] for i in p)


def test_shares_are_checked():
    assert parse_share('2:1') == (2, 1)
    for bad in ('2', '2:2', '0:0', '-1:0', 'a:b', '2:-1'):
        with pytest.raises(ValueError, match='W:w'):
            parse_share(bad)


def test_the_merge_puts_loads_in_order_and_refuses_gaps(tmp_path):
    a = [{'load': 0, 'success': True}, {'load': 2, 'success': False}]
    b = [{'load': 1, 'success': True}]
    assert [r['load'] for r in merge([a, b], 3)] == [0, 1, 2]
    with pytest.raises(ValueError, match=r'missing \[3\]'):
        merge([a, b], 4)
    with pytest.raises(ValueError, match=r'repeated \[1\]'):
        merge([a, b, b], 3)
    (tmp_path / 'evaluation.json').write_text(json.dumps({'seed': 5, 'wall_s': 60.0,
                                                          'loads': a}))
    assert read_worker(tmp_path) == (5, a, 60.0)
    with pytest.raises(ValueError, match='no worker result'):
        read_worker(tmp_path / 'missing')
