"""The main job over a network: scripts/netns_demo.sh with three hosts in network namespaces.

The simulator, the robot's nodes and the station (the demo client, the recorder) each run in
a namespace of their own, joined by a bridge, DDS over UDP only. The robot's link goes down for
1 s of wall time 2 s of sim time into the first load's motion; then a second load runs from a
reset simulator. Checked: every load kept 0 contacts with the truck, the load after the cut
succeeded (and the first one too, here: see docs/MULTIHOST.md for why a 1 s cut under the
simulator's 2 s lockstep wait freezes sim time rather than stopping the arm), the cut came at
its sim time and lasted its wall time, the camera images crossed the robot's link (UDP, not
shared memory), and the namespaces, veths and bridge are gone afterwards. Skipped only where
this machine refuses `ip netns add` (tried, not guessed). The whole test took 2 min 50 s of
wall time on this 2-core machine beside one evaluation, and 4 min 52 s beside two evaluations and
a build (load average 30); the timeout only ends a hung run.
"""
import json
import os
from pathlib import Path
import signal
import subprocess
import uuid

from graph import fresh_domain, processes_of, ROOT, ros_env
import pytest

SCRIPT = ROOT / 'scripts' / 'netns_demo.sh'
CUT, CUT_AT = 1.0, 2.0  # [s of wall time], [s of sim time after the load motion starts]


def _netns_permitted() -> str:
    """'' when this process may make a network namespace (it tries one), else why not."""
    probe = f'excprobe{uuid.uuid4().hex[:6]}'
    try:
        made = subprocess.run(['ip', 'netns', 'add', probe], capture_output=True, text=True,
                              timeout=20)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f'`ip netns add` could not run: {exc}'
    if made.returncode:
        return f'`ip netns add` is refused here: {made.stderr.strip() or made.returncode}'
    subprocess.run(['ip', 'netns', 'del', probe], capture_output=True, timeout=20)
    return ''


def _ours(prefix: str) -> list:
    """What of this run's names is left: namespaces and links named <prefix>-..."""
    names = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True).stdout
    links = subprocess.run(['ip', '-o', 'link', 'show'], capture_output=True, text=True).stdout
    left = [w.split()[0] for w in names.splitlines() if w.startswith(f'{prefix}-')]
    left += [ln.split(':')[1].strip().split('@')[0] for ln in links.splitlines()
             if ln.split(':')[1].strip().startswith(f'{prefix}-')]
    return left


def test_main_job_over_three_hosts_with_a_cut_link(tmp_path):
    why = _netns_permitted()
    if why:
        pytest.skip(why)
    prefix = f't{os.getpid() % 100000}'  # names of this test's own, removed at the end
    env = ros_env(fresh_domain())
    out = tmp_path / 'netns'
    cmd = [str(SCRIPT), '--out', str(out), '--prefix', prefix, '--domain',
           env['ROS_DOMAIN_ID'], '--cut', str(CUT), '--cut-at', str(CUT_AT), '--no-video',
           '--no-setup']
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)
    try:
        log, _ = proc.communicate(timeout=1200)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGTERM)  # the script's trap removes the namespaces
        log, _ = proc.communicate(timeout=60)
        pytest.fail(f'netns_demo.sh did not end in 1200 s:\n{log[-4000:]}')
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        # Whatever happened, nothing of this run stays: its processes, then its namespaces.
        for pid in processes_of(env):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        left = _ours(prefix)
        subprocess.run([str(SCRIPT), '--prefix', prefix, '--clean'], env=env,
                       capture_output=True, timeout=120)
    print(log[-6000:])
    assert not left, f'netns_demo.sh left {left} behind'
    assert '[netns] graph ready (heard from the station)' in log, log[-4000:]
    summary = json.loads((out / 'netns_summary.json').read_text())
    assert proc.returncode == 0 and summary['ok'], log[-4000:]
    loads = [json.loads((out / f'load{k}' / 'summary.json').read_text()) for k in (1, 2)]
    for k, load in enumerate(loads, 1):
        assert load['max_contacts'] == 0, f'load {k} touched the truck: {load}'
    assert loads[1]['success'], f"the load after the cut failed: {loads[1]['reasons']}"
    assert loads[0]['success'], f"the load with the 1 s cut failed: {loads[0]['reasons']}"
    # The cut: synchronised on /clock at the station, CUT_AT into the load motion, CUT long.
    events = json.loads((out / 'events.json').read_text())
    cut = events['cut']
    assert CUT_AT - 1e-6 <= cut['down_sim'] - events['motion_start_sim'] <= CUT_AT + 0.3, cut
    assert CUT <= cut['up_wall'] - cut['down_wall'] <= CUT + 1.0, cut
    # The links carried the graph: the stereo pair (about 18 MB per second of sim time) went
    # from the simulator to the robot's perception over the veths, not through shared memory.
    link = json.loads((out / 'link.json').read_text())['spans']['load1']
    assert link['links']['robot']['received_per_sim_s'] > 10e6, link
    assert link['links']['sim']['sent_per_sim_s'] > 10e6, link
    for host in ('sim', 'robot', 'station'):
        assert link['links'][host]['sent_bytes'] > 0 and link['links'][host]['received_bytes'] > 0
    assert 0.0 < link['real_time_factor'] <= 1.5, link
    for name in ('link.txt', 'netns_summary.txt', 'bag/metadata.yaml', 'logs/sim.log',
                 'logs/control.log', 'logs/watch.log'):
        assert (out / name).is_file(), f'{name} missing'
    # The simulator's two processes write into its log, each line tagged.
    sim_log = (out / 'logs' / 'sim.log').read_text()
    assert '[physics]' in sim_log and '[stereo]' in sim_log, sim_log[-2000:]
    assert not Path('/run/netns', f'{prefix}-robot').exists()
