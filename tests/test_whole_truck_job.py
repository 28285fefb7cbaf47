"""The whole truck as a user runs it, cut short: scripts/run_demo.sh --target 2500 (the main
job's default mode, the whole truck; two or three passes of dig, load, dump and return over
DDS, every process its own, the primitives learned from the shipped bags into a fresh
library; no bag, the whole truck's default).

It checks the summary's fields (issue 12) from the figures themselves: the soil's ground truth
adds up, the machine never touched the truck, the passes stay within ceil(target / nominal
bucket) + 1, the task's own weighing agrees with what reached the truck, and the exit status
agrees with the verdict. It does not ask for SUCCESS: the verdict on a short target says
little either way (the full truck's is scripts/evaluate.sh's).
"""
import json
import math
import os
from pathlib import Path
import signal
import subprocess

from excavator_sim.scene import SceneConfig
from excavator_sim.soil import SoilConfig
from excavator_task.whole_truck import truck_full
from graph import fresh_domain, processes_of, ROOT, ros_env

TARGET = 2500.0     # [kg]
NOMINAL = 1600.0    # [kg] a full bucket (truck_run.NOMINAL_BUCKET_KG)
FIELDS = ('result', 'passes', 'truck_payload_kg', 'rated_payload_kg', 'spilled_kg',
          'load_centre_offset_m', 'cycle_time_median_s', 'productivity_t_per_h', 'contacts',
          'cycle_time_s', 'cycle_bound_s')


def test_run_demo_whole_truck_digs_loads_and_weighs_pass_after_pass(tmp_path):
    env = ros_env(fresh_domain())
    out = tmp_path / 'truck'
    try:
        # The timeout only ends a hung job (sim time runs as fast as the machine allows).
        proc = subprocess.run([str(ROOT / 'scripts' / 'run_demo.sh'),
                               '--target', str(TARGET), '--out', str(out),
                               '--no-video', '--library', str(tmp_path / 'library')],
                              env=env, capture_output=True, text=True, timeout=2400)
    finally:
        left = [pid for pid in processes_of(env)]
        for pid in left:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    log = proc.stdout + proc.stderr
    for phase in ('[demo] graph ready', '[library] learned dig', '[approach] pass 1',
                  '[dig] pass 1', '[dump] pass 1', '[return] pass 1', '[pass] pass 2',
                  '[demo] stopping the graph'):
        assert phase in log, f'{phase!r} missing:\n{log[-4000:]}'
    s = json.loads((out / 'summary.json').read_text())
    print('\n' + (out / 'summary.txt').read_text())
    for name in FIELDS:
        assert name in s, f'{name} missing from summary.json'
    assert s['result'] in ('SUCCESS', 'FAILED')
    assert (proc.returncode == 0) == (s['result'] == 'SUCCESS'), log[-3000:]
    assert s['rated_payload_kg'] == TARGET
    # Each pass was dug, weighed and dumped: no more than the target's passes allow.
    assert 2 <= s['passes'] <= math.ceil(TARGET / NOMINAL) + 1
    assert len(s['fills_kg']) == len(s['weighed_kg']) == s['passes']
    # The bucket's heaped capacity, give or take the one particle that the last draw rounds to.
    most = SoilConfig().bucket_capacity + SceneConfig().particle_mass
    assert all(0.0 < f <= most for f in s['fills_kg']), s['fills_kg']
    # The task stopped by its own rule on its own estimate (the loads it weighed), or at the
    # most passes.
    assert truck_full(sum(s['weighed_kg']), TARGET, NOMINAL) or 'the most for' in s['message']
    # What the truck holds (/sim/soil) is what the task weighed, within 8 %: what spills
    # off the bucket between the weighing and the bed, and the weighing's own error.
    assert s['truck_payload_kg'] > 0.0
    assert abs(sum(s['weighed_kg']) / s['truck_payload_kg'] - 1.0) < 0.08
    # The soil adds up: the truck's and the spilled are part of what was dug.
    assert s['truck_payload_kg'] + s['spilled_kg'] <= s['dug_kg'] + 1.0
    assert s['contacts'] == 0
    assert s['load_centre_offset_m'] < 1.0
    assert 0.0 < s['cycle_bound_s'] <= s['cycle_time_s'] < s['cycle_time_median_s']
    assert s['productivity_t_per_h'] > 0.0
    assert not left, f'processes left over: {left}'
    assert (tmp_path / 'library' / 'dig.json').is_file()
    assert Path(out / 'summary.txt').read_text().startswith('result')
    assert not (out / 'bag').exists()   # no bag unless --record
