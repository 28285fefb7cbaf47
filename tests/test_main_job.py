"""The main job as a user runs it: scripts/run_demo.sh, headless, every process its own.

It checks what the job promises whatever the load's outcome: the phases are shown, the outputs
are written, the exit status agrees with the summary's verdict and thresholds, and no process is
left over. Whether the load meets the targets is measured by scripts/evaluate.sh
(docs/BENCHMARKS.md).
"""
import json
import subprocess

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
    proc = subprocess.run([str(ROOT / 'scripts' / 'run_demo.sh'), '--out', str(out),
                           '--library', str(tmp_path / 'library')],
                          env=env, capture_output=True, text=True, timeout=600)
    log = proc.stdout + proc.stderr
    for phase in ('[demo] graph ready', '[perception]', '[library] learned load_left',
                  '[demo] stopping the graph'):
        assert phase in log, f'{phase!r} missing:\n{log[-4000:]}'
    summary = json.loads((out / 'summary.json').read_text())
    assert (proc.returncode == 0) == summary['success'], log[-3000:]
    if not summary['success']:
        assert summary['failed_step'] and summary['reasons'], summary
    for name in ('summary.txt', 'paths.png', 'bag/metadata.yaml'):
        assert (out / name).is_file(), f'{name} missing'
    assert 'result' in (out / 'summary.txt').read_text()
    left = _ours() - before
    assert not left, f'processes left over: {left}'
    assert (tmp_path / 'library' / 'load_left.json').is_file()
