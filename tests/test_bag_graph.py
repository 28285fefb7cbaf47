"""Recording and replay as a user runs them: scripts/record_demo.sh and scripts/play_bag.sh.

One simulator (--no-stereo, at 4x real time) runs for the module. This pytest process listens
over DDS with raw subscriptions, so that what it got can be compared byte for byte with what the
recorder wrote. Playback goes to a ROS domain of its own, so that it does not mix with the sim.
"""
import os
from pathlib import Path
import signal
import time
from typing import Dict, List

from diagnostic_msgs.msg import DiagnosticArray
from excavator_bags.bagio import BagWriter, open_bag
from excavator_bags.recorder import clock_stamp_ns
from excavator_interfaces.msg import PayloadStatus
from graph import fresh_domain, Listener, node_diagnostics, ros_env, Script
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.highlevel import AnyReader
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
import yaml

DEEP = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
RECORDED = ['/clock', '/joint_states', '/sim/payload', '/demo/marker']


def raw_listener(domain: int, name: str, topics) -> Listener:
    """Raw subscriptions (the serialized bytes) to (topic, type) pairs on a domain."""
    listener = Listener(name, domain)
    for topic, msg_type in topics:
        listener.record(msg_type, topic, DEEP, raw=True)
    return listener


def _padded(got: bytes, sent: bytes) -> bool:
    """`got` is `sent` as Fast DDS delivers it between processes: padded with 0-3 zero bytes
    to a multiple of 4. Only messages published inside their recorder's own process (its
    markers) or serialized by hand (below) reach a bag unpadded."""
    pad = got[len(sent):]
    return got[:len(sent)] == sent and len(pad) < 4 and not any(pad) and len(got) % 4 == 0


def _log(script: Script) -> str:
    """A script's output, also after stop() (which closes the log)."""
    return script.log_path.read_text()


def _stamp_ns(raw: bytes) -> int:
    s = deserialize_message(raw, JointState).header.stamp
    return s.sec * 1_000_000_000 + s.nanosec


@pytest.fixture(scope='module')
def sim(tmp_path_factory):
    domain = fresh_domain()
    env = ros_env(domain)
    logs = tmp_path_factory.mktemp('bag_graph')
    # 4x, not --fast: a site asleep at rest runs hundreds of times real time, and its /clock and
    # joint states at 100 Hz of sim time would flood a recorder on a loaded machine.
    script = Script(['start_sim.sh', '--no-stereo', '-p', 'real_time_factor:=4.0'], env,
                    logs / 'start_sim.log')
    listener = raw_listener(domain, 'bag_test_listener',
                            [('/clock', Clock), ('/joint_states', JointState),
                             ('/diagnostics', DiagnosticArray)])
    try:
        listener.wait_for(lambda: len(listener.get('/joint_states')) > 10, 90.0,
                          'joint states from the simulator\n' + script.output()[-3000:])
        yield env, listener, logs
    finally:
        listener.close()
        rc = script.stop(signal.SIGTERM)
        assert rc in (0, 143), f'start_sim.sh ended with {rc}:\n{script.output()[-3000:]}'


def _sim_now(listener) -> int:
    clocks = listener.get('/clock')
    return clock_stamp_ns(clocks[-1]) if clocks else 0


def _wait_sim_ns(listener, t_ns: int, what: str) -> None:
    listener.wait_for(lambda: _sim_now(listener) >= t_ns, 120.0, what)


def _record(sim, name: str, sim_seconds: float, sig: int, during=None, stall: float = 0.0):
    """Start record_demo.sh, let it record `sim_seconds` of sim time, stop it with `sig`.

    `stall` [s]: in the middle, the recorder process is stopped (SIGSTOP) for that much sim
    time, as a busy machine may hold it up, and then continued. Returns the bag, the script,
    its exit status, the newest joint state's stamp [ns] at the stop, and the sim time [ns]
    at which the stall began (None without one).
    """
    env, listener, logs = sim
    out = logs / name
    rec = Script(['record_demo.sh', str(out)], env, logs / f'{name}.log')
    listener.wait_for(lambda: all(f'recording {t} ' in rec.output() for t in RECORDED), 30.0,
                      f'the recorder to subscribe to {RECORDED}\n{rec.output()[-2000:]}')
    if during:
        during()
    listener.clear()
    listener.wait_for(lambda: listener.get('/clock'), 10.0, '/clock')
    start = _sim_now(listener)
    held = None
    if stall:
        held = start + int((sim_seconds - stall) / 2 * 1e9)
        _wait_sim_ns(listener, held, 'the stall')
        rec.proc.send_signal(signal.SIGSTOP)  # record_demo.sh execs the recorder: its pid
        try:
            _wait_sim_ns(listener, held + int(stall * 1e9), f'{stall} s of sim time stalled')
        finally:
            rec.proc.send_signal(signal.SIGCONT)
    _wait_sim_ns(listener, start + int(sim_seconds * 1e9), f'{sim_seconds} s of sim time')
    if sig == signal.SIGKILL:
        # Before a kill, the recorder must have flushed chunks: the bag file grows with them.
        listener.wait_for(lambda: sum(f.stat().st_size for f in out.glob('*.mcap')) > 32768,
                          30.0, f'the recorder to flush chunks to {out}')
    at_stop = max(_stamp_ns(m) for m in listener.get('/joint_states'))
    rc = rec.stop(sig)
    return out, rec, rc, at_stop, held


def _diagnostics(listener, node: str, monitors) -> List[dict]:
    arrays = [deserialize_message(raw, DiagnosticArray) for raw in listener.get('/diagnostics')]
    return node_diagnostics(arrays, node, monitors)


def _table(output: str) -> Dict[str, Dict[str, int]]:
    """The recorder's exit table: topic -> received, written, failed, lost."""
    rows, inside = {}, False
    for line in output.splitlines():
        if line.startswith('topic ') and 'received' in line:
            inside = True
            continue
        parts = line.split()
        if inside and len(parts) == 6 and line.startswith('/'):
            rows[parts[0]] = dict(zip(('received', 'written', 'failed', 'lost'),
                                      map(int, parts[2:])))
        elif inside:
            inside = False
    return rows


def _contiguous(stamps: List[int]) -> None:
    """Joint states come every 10 ms of sim time: a gap is a lost message."""
    gaps = [(a, b) for a, b in zip(stamps, stamps[1:]) if b - a != 10_000_000]
    assert not gaps, f'{len(gaps)} gaps in the joint states, first {gaps[:3]}'


@pytest.fixture(scope='module')
def recorded(sim):
    """A bag recorded with SIGINT, and what the listener got meanwhile."""
    _, listener, _ = sim
    late = [Float64MultiArray(data=[float(i), 0.5, -1.0, 2.0]) for i in range(5)]

    def publish_a_late_topic():
        """/teleop/command appears after the recorder started: its re-scan must pick it up."""
        pub = listener.node.create_publisher(Float64MultiArray, '/teleop/command', DEEP)
        listener.wait_for(lambda: pub.get_subscription_count() > 0, 10.0,
                          'the recorder to subscribe to /teleop/command')
        for msg in late:
            pub.publish(msg)
    # 4 s of sim time stalled: about 840 messages held up, more than the transport buffers,
    # so that only the publishers' history repairs them (a depth of 10 lost about 200 a topic).
    out, rec, rc, _, held = _record(sim, 'round_trip', 8.0, signal.SIGINT, publish_a_late_topic,
                                    stall=4.0)
    diagnostics = _diagnostics(listener, 'record_demo', RECORDER_MONITORS)
    return (out, rec, rc, listener.get('/joint_states'), [list(m.data) for m in late], held,
            diagnostics)


RECORDER_MONITORS = ('recording', 'write time per message')


def test_round_trip_matches_the_wire(recorded):
    out, rec, rc, wire_joints, late, held, _ = recorded
    log = _log(rec)
    assert rc == 0, log[-3000:]
    table = _table(log)
    print('\n' + log[log.find('record_demo: closed'):])
    assert set(table) == set(RECORDED) | {'/teleop/command'}, log[-3000:]
    with open_bag(out) as bag:
        assert bag.notes == []
        counts = {t: i.count for t, i in bag.topics.items()}
        joints = list(bag.messages(['/joint_states']))
        clocks = list(bag.messages(['/clock']))
        markers = [deserialize_message(m.data, String).data for m in bag.messages(
            ['/demo/marker'])]
        teleop = [m.data for m in bag.messages(['/teleop/command'])]
    for topic, row in table.items():
        assert row['received'] == row['written'] == counts[topic], (topic, row, counts)
        assert row['failed'] == 0 and row['lost'] == 0, (topic, row)
    assert markers == ['start', 'stop']
    # (By content: rclpy leaves the CDR alignment bytes of a message it serializes undefined.)
    assert [list(deserialize_message(m, Float64MultiArray).data) for m in teleop] == late
    assert counts['/joint_states'] > 300
    stamps = [_stamp_ns(m.data) for m in joints]
    _contiguous(stamps)
    # Timestamps are sim time: each /clock message is stamped with its own value, and a joint
    # state is stamped with the sim time at which the recorder took it: from its first /clock
    # (what came before is held and written with that time) to the stall (what was held up in
    # it was taken late, and is stamped so).
    assert all(m.timestamp == clock_stamp_ns(m.data) for m in clocks)
    first = clocks[0].timestamp
    # How far behind the recorder took them depends on how busy the machine is (beside two
    # busy loops it was 4 s of sim time behind, 1 s of wall time at 4x real time), so only sim
    # time against wall time is told apart here: a wall-time stamp would be 1.8e18 ns off.
    lag = sorted(abs(m.timestamp - s) for m, s in zip(joints, stamps) if first <= s < held)
    assert len(lag) > 100 and lag[len(lag) // 2] < 30_000_000_000
    # Byte for byte what this process got over DDS, over the window both saw.
    wire = {_stamp_ns(m): m for m in wire_joints}
    lo, hi = max(min(wire), stamps[0]), min(max(wire), stamps[-1])
    assert hi - lo > 2_000_000_000, 'the windows hardly overlap'
    in_bag = {s: m.data for s, m in zip(stamps, joints) if lo <= s <= hi}
    on_wire = {s: m for s, m in wire.items() if lo <= s <= hi}
    assert in_bag.keys() == on_wire.keys()
    assert all(in_bag[s] == on_wire[s] for s in in_bag)
    # rosbags reads it the same, with its own types from the bag.
    with AnyReader([out]) as reader:
        conns = [c for c in reader.connections if c.topic == '/sim/payload']
        payloads = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(conns)]
    assert len(payloads) == counts['/sim/payload'] and payloads[-1].total == 100


def test_the_recorder_reports_on_diagnostics(recorded):
    """While it records, /diagnostics says what it wrote and that nothing was lost (the
    stall included), and times its writes."""
    diagnostics = recorded[6]
    assert diagnostics, 'no /diagnostics from record_demo while it recorded'
    newest = diagnostics[-1]
    print(f"\nrecord_demo /diagnostics: {newest['recording'][1]}; "
          f"{newest['write time per message'][1]}")
    assert newest['recording'][0] == 0, newest['recording']
    assert int(newest['recording'][2]['written']) > 0
    assert newest['recording'][2]['lost'] == '0'


def test_the_mcap_package_agrees_with_metadata(recorded):
    out = recorded[0]
    meta = yaml.safe_load((out / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    listed = {t['topic_metadata']['name']: t['message_count']
              for t in meta['topics_with_message_count']}
    with open(out / meta['relative_file_paths'][0], 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        counts = {summary.channels[c].topic: n
                  for c, n in summary.statistics.channel_message_counts.items()}
        decoded: Dict[str, int] = {}
        last_payload = None
        for _, channel, _, msg in reader.iter_decoded_messages():
            decoded[channel.topic] = decoded.get(channel.topic, 0) + 1
            if channel.topic == '/sim/payload':
                last_payload = msg
    assert counts == listed == decoded
    assert meta['message_count'] == sum(listed.values())
    assert last_payload.total == 100 and last_payload.particle_mass == 16.0


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM, signal.SIGKILL],
                         ids=['SIGINT', 'SIGTERM', 'SIGKILL'])
def test_a_stopped_or_killed_recorder_leaves_a_readable_bag(sim, sig):
    # A kill loses what came after the recorder's last flush (every 0.2 s of wall time): record
    # long enough for several.
    out, rec, rc, wire_last, _ = _record(sim, f'stop_{sig.name}',
                                         8.0 if sig == signal.SIGKILL else 2.0, sig)
    with open_bag(out) as bag:
        counts = {t: i.count for t, i in bag.topics.items()}
        stamps = [_stamp_ns(m.data) for m in bag.messages(['/joint_states'])]
        notes = list(bag.notes)
    _contiguous(stamps)
    if sig == signal.SIGKILL:
        assert rc == -signal.SIGKILL
        assert any('no footer' in n for n in notes), notes
        assert counts['/joint_states'] > 100
        # What the kill cost: sim time between the last joint state this process had when it
        # sent the kill and the last one in the bag (the recorder flushes every 0.2 s of wall
        # time; the simulator runs at 4x real time).
        print(f'\nSIGKILL: bag ends {(wire_last - stamps[-1]) * 1e-9:.3f} s of sim time before '
              'the last joint state this process had at the kill')
        return
    assert rc == 0, _log(rec)[-3000:]
    assert notes == []
    table = _table(_log(rec))
    assert table and all(row['received'] == row['written'] == counts[t]
                         for t, row in table.items()), (table, counts)
    assert stamps[-1] >= wire_last, 'the bag ends before the stop'


def test_all_but_what_exclude_regex_matches(sim):
    """--all --exclude-regex, as ros2 bag record's: the matched topics are not subscribed."""
    env, listener, logs = sim
    out = logs / 'exclude'
    rec = Script(['record_demo.sh', str(out), '--all', '--exclude-regex', '^/joint_states$'],
                 env, logs / 'exclude.log')
    listener.wait_for(lambda: 'recording /clock ' in rec.output(), 30.0,
                      f'the recorder to subscribe to /clock\n{rec.output()[-2000:]}')
    # Subscribed is not matched yet: wait until data reaches the bag (it flushes every 0.2 s
    # of wall time; the scans alone are 17 kB each).
    listener.wait_for(lambda: sum(f.stat().st_size for f in out.glob('*.mcap')) > 65536,
                      60.0, f'the recorder to write data to {out}')
    assert rec.stop(signal.SIGINT) == 0, _log(rec)[-3000:]
    with open_bag(out) as bag:
        assert '/clock' in bag.topics and bag.topics['/clock'].count > 0
        assert '/joint_states' not in bag.topics
        assert '/scan/upper' in bag.topics or '/sim/payload' in bag.topics
    assert 'recording /joint_states ' not in _log(rec)


def test_a_bad_exclude_regex_is_refused_with_the_reason(sim):
    env, _, logs = sim
    rec = Script(['record_demo.sh', str(logs / 'bad_re'), '--all', '--exclude-regex', '(['],
                 env, logs / 'bad_re.log')
    assert rec.proc.wait(60) == 2
    assert 'is not a regular expression' in _log(rec)
    assert not (logs / 'bad_re').exists()


def test_play_replays_bytes_order_and_clock(recorded, sim, tmp_path):
    out = recorded[0]
    play_domain = fresh_domain()
    env = ros_env(play_domain)
    listener = raw_listener(play_domain, 'bag_test_player_listener', [
        ('/clock', Clock), ('/joint_states', JointState), ('/sim/payload', PayloadStatus),
        ('/demo/marker', String), ('/teleop/command', Float64MultiArray),
        ('/diagnostics', DiagnosticArray)])
    try:
        with open_bag(out) as bag:
            expected = {t: [m.data for m in bag.messages([t])] for t in bag.topics}
            duration = bag.duration_ns * 1e-9
        began = time.monotonic()
        player = Script(['play_bag.sh', str(out), '--rate', '2', '--wait-for-subscribers', '20'],
                        env, tmp_path / 'play.log')
        assert player.proc.wait(60) == 0, _log(player)[-3000:]
        took = time.monotonic() - began
        player.stop()
        listener.wait_for(lambda: len(listener.get('/clock')) >= len(expected['/clock']), 5.0,
                          'the last /clock messages')
        for topic, sent in expected.items():
            got = listener.get(topic)
            if topic == '/demo/marker':  # the recorder's own: unpadded in the bag (see _padded)
                assert len(got) == len(sent) and all(map(_padded, got, sent)), (got, sent)
            else:
                assert got == sent, f'{topic}: not the bytes of the bag in its order'
        assert took >= 0.9 * duration / 2, 'played faster than the timing of the bag'
        # /diagnostics, while it played: how late it published against the bag's timing.
        played = _diagnostics(listener, 'play_bag', ('lateness against the bag timing',))
        assert played, 'no /diagnostics from play_bag while it played'
        lateness = played[-1]['lateness against the bag timing']
        print(f'\nplay_bag /diagnostics: {lateness[1]}')
        assert 'p50 [ms]' in lateness[2]
    finally:
        listener.close()


def test_play_makes_a_clock_for_a_bag_without_one(sim, tmp_path):
    bag_dir = tmp_path / 'no_clock'
    marker = [bytes(serialize_message(String(data=text))) for text in ('hello', 'stop')]
    with BagWriter(bag_dir) as out:
        out.add_topic('/demo/marker', 'std_msgs/msg/String')
        out.write('/demo/marker', 10_000_000_000, marker[0])
        out.write('/demo/marker', 10_500_000_000, marker[1])
    play_domain = fresh_domain()
    listener = raw_listener(play_domain, 'bag_test_clock_listener',
                            [('/clock', Clock), ('/demo/marker', String)])
    try:
        player = Script(['play_bag.sh', str(bag_dir), '--wait-for-subscribers', '20'],
                        ros_env(play_domain), tmp_path / 'play.log')
        assert player.proc.wait(60) == 0, _log(player)[-3000:]
        player.stop()
        listener.wait_for(lambda: len(listener.get('/demo/marker')) == 2, 5.0, 'the markers')
        got = listener.get('/demo/marker')
        assert len(got) == 2 and all(map(_padded, got, marker)), (got, marker)
        clocks = [clock_stamp_ns(c) for c in listener.get('/clock')]
        # 100 Hz of bag time from the first message to the last: 10.00, 10.01, ... 10.50 s.
        assert clocks == [10_000_000_000 + i * 10_000_000 for i in range(51)]
    finally:
        listener.close()


def test_scripts_refuse_bad_bags_with_a_reason(sim, tmp_path):
    env = sim[0]
    (tmp_path / 'empty').mkdir()
    for script in ('bag_info.sh', 'play_bag.sh'):
        s = Script([script, str(tmp_path / 'empty')], env, tmp_path / f'{script}.log')
        assert s.proc.wait(30) != 0
        s.stop()
        assert 'the directory is empty' in _log(s)
    existing = Script(['record_demo.sh', str(tmp_path / 'empty')], env, tmp_path / 'rec.log')
    assert existing.proc.wait(30) == 2
    existing.stop()
    assert 'already exists' in _log(existing)
    assert os.listdir(tmp_path / 'empty') == []
    assert Path(tmp_path / 'empty').is_dir()
