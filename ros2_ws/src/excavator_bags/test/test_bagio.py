"""bagio, the pure bag core: write, read back byte for byte, recover, and refuse bad bags."""
import json
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import textwrap

from excavator_bags import bagio
from excavator_bags.bagio import BagError, BagWriter, open_bag, qos_dict
from mcap.exceptions import McapError
from mcap.reader import make_reader
import numpy as np
import pytest
from rosbags.typesys import get_typestore, Stores
import yaml

STORE = get_typestore(Stores.ROS2_JAZZY)
PKG_SRC = Path(__file__).resolve().parents[1]


def _string(text: str) -> bytes:
    msg = STORE.types['std_msgs/msg/String'](data=text)
    return bytes(STORE.serialize_cdr(msg, 'std_msgs/msg/String'))


def _joints(t_ns: int) -> bytes:
    types = STORE.types
    sec, nsec = divmod(t_ns, 10**9)
    header = types['std_msgs/msg/Header'](
        stamp=types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nsec), frame_id='')
    msg = types['sensor_msgs/msg/JointState'](
        header=header, name=['swing_joint', 'boom_joint'], position=np.array([t_ns * 1e-9, 1.0]),
        velocity=np.zeros(2), effort=np.zeros(2))
    return bytes(STORE.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))


def _payload_cdr() -> bytes:
    """excavator_interfaces/PayloadStatus, serialized by a store that knows it from its .msg."""
    types = bagio.Types()
    types.ensure('excavator_interfaces/msg/PayloadStatus')
    t = types.store.types
    msg = t['excavator_interfaces/msg/PayloadStatus'](
        header=t['std_msgs/msg/Header'](stamp=t['builtin_interfaces/msg/Time'](sec=1, nanosec=0),
                                        frame_id='world'),
        total=100, in_bucket=60, in_truck=30, spilled=10, in_flight=0, particle_mass=16.0)
    return bytes(types.store.serialize_cdr(msg, 'excavator_interfaces/msg/PayloadStatus'))


def _write_demo(path: Path, zstd: bool = False, storage: str = 'mcap', flush_every: int = 0):
    """A small bag: markers, joint states at 100 Hz, payload at 10 Hz; returns what was written."""
    written = []
    with BagWriter(path, zstd=zstd, storage=storage) as out:
        out.add_topic('/demo/marker', 'std_msgs/msg/String', qos=[qos_dict(depth=100)])
        out.add_topic('/joint_states', 'sensor_msgs/JointState')  # short form accepted
        out.add_topic('/sim/payload', 'excavator_interfaces/msg/PayloadStatus',
                      qos=[qos_dict('reliable', 'transient_local', 1)])
        rows = [('/demo/marker', 1_000_000_000, _string('start'))]
        rows += [('/joint_states', 1_000_000_000 + i * 10_000_000,
                  _joints(1_000_000_000 + i * 10_000_000)) for i in range(200)]
        rows += [('/sim/payload', 1_000_000_000 + i * 100_000_000, _payload_cdr())
                 for i in range(20)]
        rows.append(('/demo/marker', 2_990_000_000, _string('stop')))
        rows.sort(key=lambda r: r[1])
        for i, (topic, t, data) in enumerate(rows):
            out.write(topic, t, data)
            written.append((topic, t, data))
            if flush_every and i % flush_every == flush_every - 1:
                out.flush()
    return written


@pytest.mark.parametrize('zstd, storage', [(False, 'mcap'), (True, 'mcap'), (False, 'sqlite3')])
def test_round_trip_is_byte_for_byte_in_time_order(tmp_path, zstd, storage):
    bag_dir = tmp_path / 'demo'
    written = _write_demo(bag_dir, zstd=zstd, storage=storage, flush_every=37)
    assert (bag_dir / 'metadata.yaml').is_file()
    with open_bag(bag_dir) as bag:
        assert bag.notes == []
        assert bag.storage == storage
        assert bag.compression == ('zstd' if zstd else '')
        assert {t: i.count for t, i in bag.topics.items()} == {
            '/demo/marker': 2, '/joint_states': 200, '/sim/payload': 20}
        assert bag.topics['/joint_states'].msgtype == 'sensor_msgs/msg/JointState'
        assert bag.topics['/sim/payload'].msgtype == 'excavator_interfaces/msg/PayloadStatus'
        assert bag.start_ns == 1_000_000_000 and bag.end_ns == 2_990_000_000
        got = list(bag.messages())
        assert sorted((m.topic, m.timestamp, m.data) for m in got) == sorted(written)
        stamps = [m.timestamp for m in got]
        assert stamps == sorted(stamps)
        only = list(bag.messages(['/demo/marker']))
        assert [bag.deserialize(m).data for m in only] == ['start', 'stop']
        payload = bag.deserialize(next(bag.messages(['/sim/payload'])))
        assert (payload.in_bucket, payload.in_truck, payload.particle_mass) == (60, 30, 16.0)
        latched = bag.topics['/sim/payload'].qos
        if storage == 'mcap' or latched:
            assert latched[0]['durability'] == 'transient_local' and latched[0]['depth'] == 1


def test_messages_come_out_in_time_order_across_chunks(tmp_path):
    """Written out of order over several chunks; read back sorted by timestamp."""
    with BagWriter(tmp_path / 'b') as out:
        out.add_topic('/a', 'std_msgs/msg/String')
        out.add_topic('/b', 'std_msgs/msg/String')
        for t in (50, 10, 40):
            out.write('/a', t, _string(f'a{t}'))
        out.flush()
        for t in (30, 20, 60):
            out.write('/b', t, _string(f'b{t}'))
    with open_bag(tmp_path / 'b') as bag:
        assert [(m.topic, m.timestamp) for m in bag.messages()] == [
            ('/a', 10), ('/b', 20), ('/b', 30), ('/a', 40), ('/a', 50), ('/b', 60)]


def test_the_mcap_package_reads_what_bagio_writes(tmp_path):
    _write_demo(tmp_path / 'z', zstd=True)
    with open(tmp_path / 'z' / 'z.mcap', 'rb') as f:
        summary = make_reader(f).get_summary()
    counts = {summary.channels[c].topic: n
              for c, n in summary.statistics.channel_message_counts.items()}
    assert counts == {'/demo/marker': 2, '/joint_states': 200, '/sim/payload': 20}
    assert {s.name for s in summary.schemas.values()} >= {
        'excavator_interfaces/msg/PayloadStatus'}


def test_list_topics_and_bag_info(tmp_path, capsys):
    _write_demo(tmp_path / 'i')
    topics = bagio.list_topics(tmp_path / 'i')
    assert topics['/joint_states'].count == 200
    assert bagio.main([str(tmp_path / 'i')]) == 0
    out = capsys.readouterr().out
    assert 'Messages:     222' in out and 'Duration:     1.990 s' in out
    assert '/sim/payload' in out and 'excavator_interfaces/msg/PayloadStatus' in out
    assert bagio.main([str(tmp_path / 'nothing')]) == 1
    assert 'no such bag directory' in capsys.readouterr().err


# --- bad inputs: every error names the file and the problem ------------------------------------
def test_missing_directory(tmp_path):
    with pytest.raises(BagError, match=f'{tmp_path / "nope"}: no such bag directory'):
        open_bag(tmp_path / 'nope')


def test_empty_directory(tmp_path):
    (tmp_path / 'empty').mkdir()
    with pytest.raises(BagError, match=f'{tmp_path / "empty"}: the directory is empty'):
        open_bag(tmp_path / 'empty')


def test_no_metadata_and_no_storage_file(tmp_path):
    d = tmp_path / 'junk'
    d.mkdir()
    (d / 'notes.txt').write_text('hello')
    with pytest.raises(BagError, match=r'junk/metadata.yaml: missing, and .* no \.mcap or \.db3'):
        open_bag(d)


def test_no_metadata_is_refused_strictly_and_recovered_otherwise(tmp_path):
    _write_demo(tmp_path / 'm')
    (tmp_path / 'm' / 'metadata.yaml').unlink()
    with pytest.raises(BagError, match=r'm/metadata.yaml: missing \(was the recorder killed'):
        open_bag(tmp_path / 'm', recover=False)
    with open_bag(tmp_path / 'm') as bag:
        assert 'metadata.yaml: missing' in bag.notes[0]
        assert bag.topics['/joint_states'].count == 200
        assert len(list(bag.messages(['/joint_states']))) == 200


def test_bad_metadata(tmp_path):
    _write_demo(tmp_path / 'y')
    meta = tmp_path / 'y' / 'metadata.yaml'
    meta.write_text('rosbag2_bagfile_information: [unclosed')
    with pytest.raises(BagError, match=r'y/metadata.yaml: not readable YAML'):
        open_bag(tmp_path / 'y')
    meta.write_text('rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: mcap\n'
                    '  relative_file_paths: [other.mcap]\n')
    with pytest.raises(BagError, match=r'y/metadata.yaml: lists .*other.mcap, which does not'):
        open_bag(tmp_path / 'y')


def _cut(path: Path, keep: int) -> None:
    data = path.read_bytes()
    path.write_bytes(data[:keep])


def test_truncated_mcap_is_refused_strictly_and_its_complete_chunks_recovered(tmp_path):
    _write_demo(tmp_path / 't', flush_every=50)  # chunks of 50 messages
    mcap = tmp_path / 't' / 't.mcap'
    with open(mcap, 'rb') as f:
        chunks = sorted(make_reader(f).get_summary().chunk_indexes,
                        key=lambda c: c.chunk_start_offset)
    # Cut in the middle of the third chunk: the first two (100 messages) stay whole.
    third = chunks[2]
    _cut(mcap, third.chunk_start_offset + third.chunk_length // 2)
    with pytest.raises(BagError, match=r't/t.mcap: .*no footer .*was it killed'):
        open_bag(tmp_path / 't', recover=False)
    with open_bag(tmp_path / 't') as bag:
        assert sum(t.count for t in bag.topics.values()) == 100
        got = list(bag.messages())
        assert len(got) == 100
        assert [m.timestamp for m in got] == sorted(m.timestamp for m in got)
        assert 'recovered 100 messages in 2 complete chunks' in bag.notes[-1]
        assert 'incomplete record' in bag.notes[-1]


def test_mcap_truncated_in_its_header_or_not_mcap_at_all(tmp_path):
    _write_demo(tmp_path / 'h')
    mcap = tmp_path / 'h' / 'h.mcap'
    _cut(mcap, 5)
    with pytest.raises(BagError, match=r'h/h.mcap: is truncated inside the MCAP magic'):
        open_bag(tmp_path / 'h')
    _write_demo(tmp_path / 'g')
    (tmp_path / 'g' / 'g.mcap').write_bytes(b'this is not an mcap file, but long enough' * 4)
    with pytest.raises(BagError, match=r'g/g.mcap: does not start with the MCAP magic'):
        open_bag(tmp_path / 'g')


def test_corrupt_chunk_is_named(tmp_path):
    _write_demo(tmp_path / 'c', zstd=True)
    mcap = tmp_path / 'c' / 'c.mcap'
    with open(mcap, 'rb') as f:
        chunk = make_reader(f).get_summary().chunk_indexes[0]
    data = bytearray(mcap.read_bytes())
    start = chunk.chunk_start_offset + chunk.chunk_length - 40
    data[start:start + 16] = b'\xff' * 16  # inside the compressed records, footer intact
    mcap.write_bytes(bytes(data))
    with pytest.raises(BagError, match=r'c/c.mcap: cannot read a message'):
        with open_bag(tmp_path / 'c') as bag:
            list(bag.messages())


def test_unknown_message_type(tmp_path):
    with BagWriter(tmp_path / 'u') as out:
        with pytest.raises(BagError, match=r'u: topic /thing: unknown message type '
                           r'nope_msgs/msg/Thing: it is not in the ROS 2 Jazzy typestore'):
            out.add_topic('/thing', 'nope_msgs/msg/Thing')
        with pytest.raises(BagError, match=r"'Thing' is not a ROS 2 message type name"):
            out.add_topic('/thing', 'Thing')
        with pytest.raises(BagError, match=r'u: topic /thing was not added'):
            out.write('/thing', 1, b'')


def test_unknown_nested_type_names_its_user(tmp_path, monkeypatch):
    msg_dir = tmp_path / 'share' / 'mine_msgs' / 'msg'
    msg_dir.mkdir(parents=True)
    (msg_dir / 'Outer.msg').write_text('nope_msgs/Inner inner\nint32 x\n')
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path))
    with pytest.raises(BagError, match=r'unknown message type nope_msgs/msg/Inner '
                       r'\(used by mine_msgs/msg/Outer\)'):
        bagio.Types().ensure('mine_msgs/msg/Outer')


def test_topic_not_in_bag(tmp_path):
    _write_demo(tmp_path / 'n')
    with open_bag(tmp_path / 'n') as bag:
        with pytest.raises(BagError, match=r'n: topic /truck/pose is not in the bag; it has '
                           r'/demo/marker, /joint_states, /sim/payload'):
            bag.messages(['/joint_states', '/truck/pose'])


def test_writer_never_overwrites(tmp_path):
    _write_demo(tmp_path / 'w')
    with pytest.raises(BagError, match=r'w: already exists'):
        BagWriter(tmp_path / 'w')
    with pytest.raises(BagError, match=r'no such directory to create the bag in'):
        BagWriter(tmp_path / 'missing' / 'w')


# --- a writer killed with SIGKILL ---------------------------------------------------------------
KILLED_WRITER = textwrap.dedent('''
    import os, signal, sys
    sys.path.insert(0, {src!r})
    from excavator_bags.bagio import BagWriter
    out = BagWriter({path!r}, zstd=True)
    out.add_topic('/n', 'std_msgs/msg/String')
    cdr = lambda i: b'\\x00\\x01\\x00\\x00' + (len(str(i)) + 1).to_bytes(4, 'little') \\
        + str(i).encode() + b'\\x00'
    for i in range(300):
        out.write('/n', i, cdr(i))
        if i % 100 == 99:
            out.flush()
    for i in range(300, 350):  # written, not flushed
        out.write('/n', i, cdr(i))
    os.kill(os.getpid(), signal.SIGKILL)
''')


def test_sigkill_keeps_everything_up_to_the_last_flush(tmp_path):
    bag_dir = tmp_path / 'k'
    code = KILLED_WRITER.format(src=str(PKG_SRC), path=str(bag_dir))
    proc = subprocess.run([sys.executable, '-c', code], env=dict(os.environ), timeout=60)
    assert proc.returncode == -signal.SIGKILL
    with open_bag(bag_dir) as bag:
        assert any('provisional' in n for n in bag.notes)
        got = list(bag.messages(['/n']))
    # Flushed: 0..299. The 50 after the last flush were in the open chunk, in memory: lost.
    assert [m.timestamp for m in got] == list(range(300))
    assert bag.deserialize(got[123]).data == '123'


# --- bag_repair: a killed recording rewritten as a closed bag -----------------------------------
KILLED_RECORDER = textwrap.dedent('''
    import os, signal, sys
    sys.path.insert(0, {src!r})
    from excavator_bags.bagio import BagWriter, qos_dict
    out = BagWriter({path!r}, custom_data={{'recorder': 'test_bagio'}})
    out.add_topic('/demo/marker', 'std_msgs/msg/String', qos=[qos_dict(depth=100)])
    out.add_topic('/sim/payload', 'excavator_interfaces/msg/PayloadStatus',
                  qos=[qos_dict('reliable', 'transient_local', 1)])
    for i, (topic, t, data) in enumerate({rows!r}):
        out.write(topic, t, data)
        if i % 40 == 39:
            out.flush()
    os.kill(os.getpid(), signal.SIGKILL)  # 11 messages written after the last flush
''')
CUT_RECORD = b'\x06' + (5000).to_bytes(8, 'little') + bytes(100)  # a chunk cut after 109 bytes


@pytest.fixture(scope='module')
def killed(tmp_path_factory):
    """A bag whose writer was SIGKILLed in-process, with a cut record at its end, and the
    messages (topic, timestamp, bytes) that it flushed before the kill."""
    rows = [('/demo/marker', 1_000_000_000, _string('start'))]
    rows += [('/sim/payload', 1_000_000_000 + (i + 1) * 10_000_000, _payload_cdr() + bytes([i]))
             for i in range(130)]
    bag_dir = tmp_path_factory.mktemp('killed') / 'k'
    code = KILLED_RECORDER.format(src=str(PKG_SRC), path=str(bag_dir), rows=rows)
    proc = subprocess.run([sys.executable, '-c', code], env=dict(os.environ), timeout=60)
    assert proc.returncode == -signal.SIGKILL
    with open(bag_dir / 'k.mcap', 'ab') as f:
        f.write(CUT_RECORD)  # as if the kill came in the middle of writing a chunk
    return bag_dir, rows[:120]


def _copy(bag_dir: Path, where: Path) -> Path:
    shutil.copytree(bag_dir, where)
    return where


def _snapshot(bag_dir: Path) -> dict:
    return {p.name: p.read_bytes() for p in bag_dir.iterdir()}


def _mcap_messages(path: Path) -> list:
    with open(path, 'rb') as f:
        return [(channel.topic, message.log_time, message.data)
                for _, channel, message in make_reader(f).iter_messages(log_time_order=True)]


def test_a_killed_bag_is_repaired_in_place(tmp_path, killed):
    bag_dir = _copy(killed[0], tmp_path / 'k')
    flushed = killed[1]
    before = _snapshot(bag_dir)
    with pytest.raises(McapError):  # the `mcap` reader needs the footer the kill left out
        _mcap_messages(bag_dir / 'k.mcap')
    with pytest.raises(BagError, match='no footer'):
        open_bag(bag_dir, recover=False)
    report = bagio.repair(bag_dir)
    assert report['repaired'] and report['result'] == str(bag_dir)
    assert report['original'] == str(tmp_path / 'k.orig')
    assert report['topics'] == {'/demo/marker': 1, '/sim/payload': 119}
    problems = ' | '.join(report['problems'])
    assert 'metadata.yaml is provisional' in problems and 'k.mcap: no footer' in problems
    assert 'truncated last record of 109 bytes' in problems
    assert report['files'] == [{'path': str(tmp_path / 'k.orig' / 'k.mcap'), 'footer': False,
                                'bytes': len(before['k.mcap']), 'truncated_bytes': 109}]
    # The original is kept, untouched, and nothing else is left beside it.
    assert sorted(os.listdir(tmp_path)) == ['k', 'k.orig']
    assert _snapshot(tmp_path / 'k.orig') == before
    # Strictly readable now, every message byte for byte with its timestamp.
    with open_bag(bag_dir, recover=False) as bag:
        assert bag.notes == []
        assert bag.compression == 'zstd'
        assert {t: i.count for t, i in bag.topics.items()} == report['topics']
        assert [(m.topic, m.timestamp, m.data) for m in bag.messages()] == flushed
        assert bag.topics['/sim/payload'].msgtype == 'excavator_interfaces/msg/PayloadStatus'
        assert bag.deserialize(next(bag.messages(['/sim/payload']))).in_truck == 30
    # And by the `mcap` package, which reads through the footer, summary and chunk index.
    assert _mcap_messages(bag_dir / 'k.mcap') == flushed
    # metadata.yaml: the true counts, start and duration; QoS and custom data kept.
    info = yaml.safe_load((bag_dir / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert {t['topic_metadata']['name']: t['message_count']
            for t in info['topics_with_message_count']} == report['topics']
    assert info['message_count'] == 120
    assert info['starting_time']['nanoseconds_since_epoch'] == flushed[0][1]
    assert info['duration']['nanoseconds'] == flushed[-1][1] - flushed[0][1]
    assert info['custom_data']['recorder'] == 'test_bagio'
    assert bagio.PROVISIONAL_KEY not in info['custom_data']
    qos = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles']
           for t in info['topics_with_message_count']}
    assert qos['/sim/payload'] == [qos_dict('reliable', 'transient_local', 1)]
    assert qos['/demo/marker'] == [qos_dict(depth=100)]
    # A second run finds nothing to do.
    assert not bagio.repair(bag_dir)['repaired']


def test_an_intact_bag_is_left_alone(tmp_path, capsys):
    _write_demo(tmp_path / 'i', zstd=True)
    before = _snapshot(tmp_path / 'i')
    report = bagio.repair(tmp_path / 'i')
    assert not report['repaired'] and report['problems'] == []
    assert report['message_count'] == 222
    assert bagio.repair_main([str(tmp_path / 'i')]) == 0
    assert 'nothing to repair' in capsys.readouterr().out
    assert _snapshot(tmp_path / 'i') == before and sorted(os.listdir(tmp_path)) == ['i']


def test_repair_out_leaves_the_original(tmp_path, killed, capsys):
    bag_dir = _copy(killed[0], tmp_path / 'k')
    before = _snapshot(bag_dir)
    out = tmp_path / 'fixed'
    assert bagio.repair_main([str(bag_dir), '--out', str(out), '--json']) == 0
    report = json.loads(capsys.readouterr().out)
    assert report['result'] == str(out) and report['original'] == str(bag_dir)
    assert _snapshot(bag_dir) == before
    assert sorted(os.listdir(tmp_path)) == ['fixed', 'k']
    with open_bag(out, recover=False) as bag:
        assert bag.notes == []
        assert [(m.topic, m.timestamp, m.data) for m in bag.messages()] == killed[1]
    assert _mcap_messages(out / 'fixed.mcap') == killed[1]
    assert bagio.repair_main([str(bag_dir), '--out', str(out)]) == 1
    assert 'fixed: already exists; --out must name a new directory' in capsys.readouterr().err


def test_an_existing_orig_is_refused(tmp_path, killed, capsys):
    bag_dir = _copy(killed[0], tmp_path / 'k')
    before = _snapshot(bag_dir)
    (tmp_path / 'k.orig').mkdir()
    with pytest.raises(BagError, match=r'k.orig: already exists \(left by an earlier repair\?\)'
                       r'.* nothing was changed\. Delete or move .*--out NEW_DIR'):
        bagio.repair(bag_dir)
    assert bagio.repair_main([str(bag_dir)]) == 1
    assert 'k.orig: already exists' in capsys.readouterr().err
    assert _snapshot(bag_dir) == before and os.listdir(tmp_path / 'k.orig') == []
    assert sorted(os.listdir(tmp_path)) == ['k', 'k.orig']


def test_what_is_not_a_bag_or_cannot_be_repaired_is_refused(tmp_path, capsys):
    junk = tmp_path / 'junk'
    junk.mkdir()
    (junk / 'notes.txt').write_text('hello')
    with pytest.raises(BagError, match=r'junk/metadata.yaml: missing, and .* holds no \.mcap or '
                       r'\.db3 file: not a rosbag2 bag; bag_repair changed nothing'):
        bagio.repair(junk)
    with pytest.raises(BagError, match=r'nope: no such bag directory'):
        bagio.repair(tmp_path / 'nope')
    with pytest.raises(BagError, match=r'notes.txt: a file, not a bag directory'):
        bagio.repair(junk / 'notes.txt')
    # A killed bag whose first chunk is damaged: named, and nothing changes.
    _write_demo(tmp_path / 'c', zstd=True, flush_every=50)
    mcap = tmp_path / 'c' / 'c.mcap'
    with open(mcap, 'rb') as f:
        chunk = min(make_reader(f).get_summary().chunk_indexes,
                    key=lambda c: c.chunk_start_offset)
    data = bytearray(mcap.read_bytes()[:chunk.chunk_start_offset + 3 * chunk.chunk_length])
    start = chunk.chunk_start_offset + chunk.chunk_length - 40
    data[start:start + 16] = b'\xff' * 16
    mcap.write_bytes(bytes(data))
    before = _snapshot(tmp_path / 'c')
    with pytest.raises(BagError, match=r'c/c.mcap: corrupt MCAP: the chunk at byte \d+ does not '
                       r'decompress .*bag_repair changed nothing'):
        bagio.repair(tmp_path / 'c')
    assert _snapshot(tmp_path / 'c') == before
    assert sorted(os.listdir(tmp_path)) == ['c', 'junk']
    assert bagio.repair_main([str(junk)]) == 1
    assert 'bag_repair: ' in capsys.readouterr().err
    with pytest.raises(SystemExit) as usage:
        bagio.repair_main([])
    assert usage.value.code == 2
