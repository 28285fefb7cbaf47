"""The evaluation on two workers as a user runs it: scripts/evaluate.sh --workers 2 --ray local.

Ray (a cluster on this machine for the run) runs each worker as a task; each worker starts a
whole graph of its own on a free ROS domain and runs its share of the loads (load i on worker
i % 2), and the driver merges them. Two loads: one a worker. The merged table must hold each
load once, in order, with the trucks that one worker would have drawn from the seed, both
succeeded, and no process left over. Sim time is lockstep in each graph, so nothing here
depends on how busy the machine is; the timeout only ends a hung run.
"""
import json
import os
import signal
import subprocess

from excavator_bringup.evaluate import random_truck
from graph import processes_of, ROOT, ros_env
import numpy as np
import pytest

SEED = 7


def test_two_ray_workers_run_their_shares_and_merge(tmp_path):
    env = ros_env(0)  # (each worker takes a free domain of its own: --domain auto)
    out = tmp_path / 'eval'
    try:
        proc = subprocess.run([str(ROOT / 'scripts' / 'evaluate.sh'), '2', '--single-pass',
                               '--seed', str(SEED),
                               '--workers', '2', '--ray', 'local', '--out', str(out),
                               '--library', str(tmp_path / 'library')],
                              env=env, capture_output=True, text=True, timeout=2400)
    finally:
        left = processes_of(env)
        for pid in left:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    log = proc.stdout[-4000:] + proc.stderr[-4000:]
    assert proc.returncode == 0, log
    assert not left, f'processes left over: {left}'
    assert 'worker 0 on' in proc.stdout and 'worker 1 on' in proc.stdout, log
    data = json.loads((out / 'evaluation.json').read_text())
    assert data['seed'] == SEED
    rows = data['loads']
    assert [r['load'] for r in rows] == [0, 1]
    rng = np.random.default_rng(SEED)
    for r in rows:
        assert r['truck_true'] == pytest.approx(list(random_truck(rng))), r['truck_true']
        assert r['success'], r['reasons']
    for w in (0, 1):
        worker = json.loads((out / f'worker_{w}' / 'evaluation.json').read_text())
        assert [r['load'] for r in worker['loads']] == [w]
    assert (out / 'evaluation.md').read_text().startswith('# Evaluation: 2 loads, seed 7')
