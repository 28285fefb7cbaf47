"""Faults injected into the real graph, as scripts/fault_test.sh runs them: the supervised graph
(scripts/lib/graph.sh: every node but the simulator respawned), a load of one pass with the
fault at a moment of its swing (full bucket), then the next load.

Two faults, one moment each, from one seed: SIGKILL of the control process mid-swing (the brakes
hold the arm within 5 cm, nothing touches the truck, the load's result says control failed, and
after control's respawn the next load succeeds) and NaN ranges from the upper laser (no
contact, a clear message that names scan/upper, and the next load succeeds once the laser is
back). The suite synchronises only on what it hears in sim time (control's progress, the
results, the clock); the wall-time bound only ends a hung run. No process may be left over.
"""
import json
import os
import shutil
import signal
import subprocess

from graph import fresh_domain, processes_of, ROOT, ros_env

SEED = 20261218


def test_control_kill_and_nan_ranges_are_held_named_and_recovered(tmp_path):
    env = ros_env(fresh_domain())
    out = tmp_path / 'faults'
    library = tmp_path / 'library'
    if (ROOT / 'library').is_dir():
        shutil.copytree(ROOT / 'library', library)   # else the suite learns it from bags/
    try:
        proc = subprocess.run(
            [str(ROOT / 'scripts' / 'fault_test.sh'), '--faults', 'control_kill,laser_nan',
             '--moments', '1', '--seed', str(SEED), '--out', str(out), '--library',
             str(library), '--no-stereo'],
            env=env, capture_output=True, text=True, timeout=1800)
    finally:
        left = [pid for pid in processes_of(env)]
        for pid in left:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    log = proc.stdout + proc.stderr
    table = json.loads((out / 'fault_table.json').read_text())
    print('\n' + (out / 'fault_table.md').read_text())
    rows = {r['fault']: r for r in table['rows']}
    assert set(rows) == {'control_kill', 'laser_nan'}, log[-4000:]

    kill = rows['control_kill']
    assert kill['t_fault'] > 0.0 and 0.15 <= kill['moment'] <= 0.85
    assert not kill['goal_success'] and kill['error_code'] == 5   # ERROR_CONTROL
    assert 'control failed' in kill['message'], kill['message']
    assert kill['hold_distance'] <= 0.05, kill          # the brakes, then the new control
    assert kill['contacts'] == 0 and kill['payload_ok']
    assert kill['restarts']['control'] >= 1
    assert kill['recovered'], kill['recovery_message']

    nan = rows['laser_nan']
    assert nan['contacts'] == 0 and nan['payload_ok']
    assert 'scan/upper' in nan['message'], nan['message']
    assert nan['recovered'], nan['recovery_message']

    for row in table['rows']:
        assert row['passed'], (row['fault'], row['failures'])
    assert proc.returncode == 0, log[-3000:]
    assert not left, f'processes left over: {left}'
