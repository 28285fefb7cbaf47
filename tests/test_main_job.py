"""The first round's main job as a user runs it: scripts/run_demo.sh --single-pass (one load
from a bucket the simulator filled), headless, every process its own.

On the default truck it must succeed by the thresholds (demo --help: delivered, spilled,
clearance and contacts, final error), and the test checks those figures itself from the
summary, with the phases shown, the outputs written, the exit status agreeing with the verdict,
and no process left over. The distribution over random trucks is scripts/evaluate.sh's
(docs/EVALUATION.md).
"""
import json
import os
from pathlib import Path
import signal
import subprocess
import time

from diagnostic_msgs.msg import DiagnosticArray
from excavator_bags.bagio import open_bag
from excavator_bringup.metrics import Thresholds
from graph import fresh_domain, node_diagnostics, processes_of, ROOT, ros_env
from rclpy.serialization import deserialize_message

# Each node of the main job's graph and the monitors it must report on /diagnostics.
MONITORS = {
    'mujoco_sim': ('real-time factor', 'stereo sync wait per render', 'effort commands ignored',
                   'lockstep waits timed out'),
    'mujoco_lasers': ('cast time per sweep',),
    'mujoco_stereo': ('image pair rate', 'render time', 'renders failed'),
    'state_publisher': ('joint_states rate', 'joint state age at /tf', 'joint states dropped'),
    'truck_pose_estimator': ('joint_states rate', 'scan/upper rate', 'scan/lower rate',
                             'stereo/left/image_raw rate', 'laser estimate latency',
                             'stereo estimate latency', 'inputs ignored'),
    'dmp_planner': ('joint_states rate', 'plan_load latency', 'joint states ignored',
                    'requests refused', 'internal errors'),
    'joint_controller': ('joint_states rate', 'control step latency', 'inputs ignored',
                         'control steps failed', 'supervisor'),
    'trajectory_follower': ('plan check latency', 'plans refused'),
    'autonomy_markers': ('plans not drawn',),
    'load_truck': ('control/status rate', 'goals refused'),
    'record_demo': ('recording', 'write time per message'),
}


def test_run_demo_runs_one_load_and_cleans_up(tmp_path):
    env = ros_env(fresh_domain())
    out = tmp_path / 'demo'
    wall0 = time.monotonic()
    # The timeout only ends a hung job: on a busy machine sim time waits for the stereo renders
    # and the controller (lockstep), and the job takes as much wall time as that needs.
    try:
        proc = subprocess.run([str(ROOT / 'scripts' / 'run_demo.sh'), '--single-pass',
                               '--out', str(out), '--library', str(tmp_path / 'library')],
                              env=env, capture_output=True, text=True, timeout=1800)
    finally:
        # The job's processes carry the mark of its environment: what outlives it is left over.
        left = [(pid, _cmdline(pid)) for pid in processes_of(env)]
        for pid, _ in left:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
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
    # The whole cycle ran (load and return) in sim time. The job's wall time depends on the
    # machine and its load: it is printed here, and timed in bench/, never asserted.
    print(f'the main job took {wall:.0f} s of wall time')
    assert 3.0 < summary['cycle_time_s'] < 20.0
    # The time-optimal timing: the cycle near the least time the limits allow along its paths
    # (the planner's margins for the feedback, control's hand-over and the dump dwell's wait).
    assert 3.0 < summary['cycle_bound_s'] <= summary['cycle_time_s']
    assert summary['cycle_time_s'] <= 1.3 * summary['cycle_bound_s']
    for name in ('summary.txt', 'paths.png', 'run.gif', 'bag/metadata.yaml'):
        assert (out / name).is_file(), f'{name} missing'
    assert 'result' in (out / 'summary.txt').read_text()
    _check_diagnostics(out / 'bag')
    assert not left, f'processes left over: {left}'
    assert (tmp_path / 'library' / 'load_left.json').is_file()
    assert (tmp_path / 'library' / 'return_left.json').is_file()


def _check_diagnostics(bag_dir) -> None:
    """Every node of the graph published /diagnostics during the job (in its bag), laid out
    as excavator_common.diagnostics promises; none of them failed at its own work."""
    with open_bag(bag_dir) as bag:
        arrays = [deserialize_message(m.data, DiagnosticArray)
                  for m in bag.messages(['/diagnostics'])]
    for node, monitors in MONITORS.items():
        reports = node_diagnostics(arrays, node, monitors)
        assert reports, f'{node} published no /diagnostics during the job'
        last = reports[-1]
        print(f'{node}: ' + '; '.join(f'{k}: {v[1]}' for k, v in last.items()))
    last = {node: node_diagnostics(arrays, node, m)[-1] for node, m in MONITORS.items()}
    assert last['joint_controller']['control steps failed'][0] == 0
    assert last['dmp_planner']['internal errors'][0] == 0
    assert last['mujoco_stereo']['renders failed'][0] == 0
    assert 'p50 [ms]' in last['dmp_planner']['plan_load latency'][2]  # it planned
    assert 'p50 [ms]' in last['trajectory_follower']['plan check latency'][2]


def _cmdline(pid: int) -> str:
    try:
        return Path(f'/proc/{pid}/cmdline').read_bytes().replace(b'\0', b' ').decode()[:200]
    except OSError:
        return '?'
