"""A killed recording repaired as a user repairs it: record_demo.sh, kill -9, bag_repair.sh.

The simulator (--no-stereo, at 4x real time) runs while scripts/record_demo.sh records a few
seconds of sim time; the recorder is then SIGKILLed, which leaves an MCAP file without footer
and a provisional metadata.yaml. Before the repair only the recovering readers read it (the
project's, Foxglove's stream reader); after scripts/bag_repair.sh, the strict ones do too (the
project's reader with recover=False, the `mcap` package's make_reader, Foxglove's indexed
reader), and every reader sees exactly the messages that the recovering reader saw before.
"""
import json
from pathlib import Path
import shutil
import signal
import subprocess
from typing import Dict, List, Tuple

from excavator_bags.bagio import BagError, open_bag
from graph import fresh_domain, Listener, ROOT, ros_env, Script
from mcap.exceptions import McapError
from mcap.reader import make_reader
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
import yaml

RECORDED = ['/clock', '/joint_states', '/sim/payload', '/demo/marker']
SIM_SECONDS = 3.0  # of sim time recorded before the kill: about 300 joint states
FOXGLOVE = ROOT / 'tools' / 'foxglove'

Messages = List[Tuple[str, int, bytes]]


def _ours(bag_dir: Path, strict: bool) -> Tuple[Dict[str, int], Messages, List[str]]:
    """The project's reader: (counts from its index or scan, messages, notes)."""
    with open_bag(bag_dir, recover=not strict) as bag:
        counts = {t: i.count for t, i in bag.topics.items()}
        messages = [(m.topic, m.timestamp, m.data) for m in bag.messages()]
        return counts, messages, list(bag.notes)


def _mcap(file: Path) -> Messages:
    """The `mcap` package's reader (it seeks to the footer, then reads through the index)."""
    with open(file, 'rb') as f:
        return [(channel.topic, message.log_time, message.data)
                for _, channel, message in make_reader(f).iter_messages()]


def _foxglove(bag_dir: Path) -> dict:
    """tools/foxglove/check_bag.mjs's JSON report (see tests/test_foxglove_decoders.py)."""
    node = shutil.which('node')
    assert node, 'Node.js 20+ is needed for the Foxglove checks (the machine image has it)'
    assert (FOXGLOVE / 'node_modules' / '@mcap' / 'core').is_dir(), \
        'tools/foxglove/node_modules is missing: run scripts/setup.sh (npm ci)'
    proc = subprocess.run([node, str(FOXGLOVE / 'check_bag.mjs'), str(bag_dir), '--json'],
                          capture_output=True, text=True, timeout=300, cwd=FOXGLOVE)
    assert proc.returncode in (0, 1), f'check_bag could not read {bag_dir}:\n{proc.stderr}'
    report = json.loads(proc.stdout)
    report['rc'] = proc.returncode
    return report


def _per_topic(messages: Messages) -> Dict[str, int]:
    counts: Dict[str, int] = {}
    for topic, _, _ in messages:
        counts[topic] = counts.get(topic, 0) + 1
    return counts


@pytest.fixture(scope='module')
def killed(tmp_path_factory):
    """A bag whose recorder was SIGKILLed while the simulator ran, and what each reader made
    of it before any repair."""
    domain = fresh_domain()
    env = ros_env(domain)
    logs = tmp_path_factory.mktemp('bag_repair_graph')
    sim = Script(['start_sim.sh', '--no-stereo', '-p', 'real_time_factor:=4.0'], env,
                 logs / 'start_sim.log')
    listener = Listener('bag_repair_test', domain)
    listener.record(Clock, '/clock', QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE),
                    keep=100)
    out = logs / 'killed'
    try:
        listener.wait_for(lambda: listener.get('/clock'), 120.0,
                          '/clock from the simulator\n' + sim.output()[-3000:])
        rec = Script(['record_demo.sh', str(out)], env, logs / 'record.log')
        listener.wait_for(lambda: all(f'recording {t} ' in rec.output() for t in RECORDED),
                          60.0, f'the recorder to subscribe to {RECORDED}\n{rec.output()[-2000:]}')
        start = listener.sim_now()
        listener.wait_sim(start + SIM_SECONDS, f'{SIM_SECONDS} s of sim time recorded')

        def flushed() -> bool:  # a second of joint states is on disk, in complete chunks
            try:
                return _ours(out, strict=False)[0].get('/joint_states', 0) >= 100
            except BagError:
                return False
        listener.wait_for(flushed, 30.0, f'the recorder to flush chunks to {out}')
        rc = rec.stop(signal.SIGKILL)
        assert rc == -signal.SIGKILL, rec.output()[-2000:]
    finally:
        listener.close()
        rc = sim.stop(signal.SIGTERM)
        assert rc in (0, 143), f'start_sim.sh ended with {rc}:\n{sim.output()[-3000:]}'
    before = {'recovered': _ours(out, strict=False), 'foxglove': _foxglove(out)}
    with pytest.raises(BagError) as strict:
        _ours(out, strict=True)
    before['strict'] = str(strict.value)
    with pytest.raises(McapError) as refused:
        _mcap(out / 'killed.mcap')
    before['mcap'] = repr(refused.value)
    before['metadata'] = yaml.safe_load((out / 'metadata.yaml').read_text())
    return out, before


def test_the_killed_bag_reads_only_with_recovery(killed):
    _, before = killed
    counts, messages, notes = before['recovered']
    assert counts['/joint_states'] >= 100 and counts['/clock'] >= 100, counts
    assert _per_topic(messages) == {t: n for t, n in counts.items() if n}
    assert any('no footer' in n for n in notes) and any('provisional' in n for n in notes)
    assert 'no footer' in before['strict']
    info = before['metadata']['rosbag2_bagfile_information']
    assert info['message_count'] == 0 and 'bagio_provisional' in info['custom_data']
    fox = before['foxglove']
    assert list(fox['files'].values()) == ['streamed'] and fox['failed'] == 0
    assert {t: r['messages'] for t, r in fox['topics'].items()} == counts
    print(f'\nbefore the repair: recovered {counts}; strict: refused; mcap: {before["mcap"]}')


def test_bag_repair_makes_it_readable_by_every_reader(killed):
    out, before = killed
    counts, messages, _ = before['recovered']
    proc = subprocess.run([str(ROOT / 'scripts' / 'bag_repair.sh'), str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    print('\n' + proc.stdout)
    assert f'{out}: repaired' in proc.stdout and 'no footer' in proc.stdout
    assert sorted(p.name for p in out.parent.glob('killed*')) == ['killed', 'killed.orig']
    # The project's reader, strictly: no recovery, the same messages, byte for byte.
    strict_counts, strict_messages, notes = _ours(out, strict=True)
    assert notes == [] and strict_counts == counts
    assert sorted(strict_messages) == sorted(messages)
    # metadata.yaml has the true counts.
    info = yaml.safe_load((out / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert {t['topic_metadata']['name']: t['message_count']
            for t in info['topics_with_message_count']} == counts
    assert info['message_count'] == len(messages)
    assert 'bagio_provisional' not in info['custom_data']
    assert info['custom_data']['recorder'] == 'record_demo'
    # The `mcap` package, which refused the killed file.
    assert sorted(_mcap(out / 'killed.mcap')) == sorted(messages)
    # Foxglove: through the index now, every message decoded, no notes.
    fox = _foxglove(out)
    assert list(fox['files'].values()) == ['indexed'] and not fox['notes'], fox['notes']
    assert fox['rc'] == 0 and fox['failed'] == 0
    assert {t: (r['messages'], r['decoded']) for t, r in fox['topics'].items()} == {
        t: (n, n) for t, n in counts.items()}
    # Run again: nothing to do, nothing changed.
    again = subprocess.run([str(ROOT / 'scripts' / 'bag_repair.sh'), str(out), '--json'],
                           capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and not json.loads(again.stdout)['repaired'], again.stderr
