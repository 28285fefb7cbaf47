"""The main job as a user runs it: scripts/run_demo.sh, headless, every process its own.

On the default truck it must succeed by the thresholds (demo --help: delivered, spilled,
clearance and contacts, final error), and the test checks those figures itself from the
summary, with the phases shown, the outputs written, the exit status agreeing with the verdict,
and no process left over. The distribution over random trucks is scripts/evaluate.sh's
(docs/EVALUATION.md).
"""
import json
import subprocess
import time

from excavator_bringup.metrics import Thresholds
from graph import fresh_domain, ROOT, ros_env


def _ours() -> set:
    out = subprocess.run(['ps', '-eo', 'pid,args'], capture_output=True, text=True).stdout
    names = ('sim_node', 'stereo_node', 'control_node', 'planner_node', 'estimator_node',
             'record_demo', 'truck_pose_estimator')
    return {line.split(None, 1)[0] for line in out.splitlines()[1:]
            if any(n in line for n in names)}


def test_run_demo_runs_one_load_and_cleans_up(tmp_path):
    before = _ours()
    env = ros_env(fresh_domain())
    out = tmp_path / 'demo'
    wall0 = time.monotonic()
    proc = subprocess.run([str(ROOT / 'scripts' / 'run_demo.sh'), '--out', str(out),
                           '--library', str(tmp_path / 'library')],
                          env=env, capture_output=True, text=True, timeout=600)
    wall = time.monotonic() - wall0
    log = proc.stdout + proc.stderr
    for phase in ('[demo] graph ready', '[perception]', '[library] learned load_left',
                  '[demo] stopping the graph'):
        assert phase in log, f'{phase!r} missing:\n{log[-4000:]}'
    summary = json.loads((out / 'summary.json').read_text())
    assert (proc.returncode == 0) == summary['success'], log[-3000:]
    print('\n' + (out / 'summary.txt').read_text())
    # The load succeeded, by the thresholds, checked here from the figures themselves.
    th = Thresholds()
    assert summary['success'], f"{summary['failed_step']}: {summary['reasons']}"
    assert summary['delivered'] >= th.min_delivered
    assert summary['spilled'] <= th.max_spilled
    assert summary['least_clearance'] >= th.min_clearance
    assert summary['max_contacts'] <= th.max_contacts
    assert summary['final_error'] <= th.max_final_error
    assert summary['primitive'] == 'load_left' and summary['side'] == 'left'
    # The whole cycle ran (load and return) in sim time, and the job in little wall time.
    assert 5.0 < summary['cycle_time'] < 20.0
    assert wall < 180.0, f'the main job took {wall:.0f} s'
    for name in ('summary.txt', 'paths.png', 'run.gif', 'bag/metadata.yaml'):
        assert (out / name).is_file(), f'{name} missing'
    assert 'result' in (out / 'summary.txt').read_text()
    left = _ours() - before
    assert not left, f'processes left over: {left}'
    assert (tmp_path / 'library' / 'load_left.json').is_file()
    assert (tmp_path / 'library' / 'return_left.json').is_file()
