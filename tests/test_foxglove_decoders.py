"""Foxglove, in bags: every message of our bags decodes with Foxglove's own decoders.

tools/foxglove/check_bag.mjs reads an MCAP with @mcap/core and decodes each message with
@foxglove/rosmsg2-serialization from the channel's ros2msg schema (@foxglove/rosmsg), the
libraries the Foxglove app is built on (pinned in tools/foxglove/package-lock.json; npm ci in
scripts/setup.sh). It runs here on the bags shipped in bags/ and on one recorded from a short
graph run with scripts/record_demo.sh --all (physics, lasers and stereo, and the state
publisher's /tf and /robot_description when the workspace has it). Every message must decode
and the counts must be bag_info's. Bags made wrong on purpose show that it does fail.
"""
import importlib.util
import json
from pathlib import Path
import shutil
import signal
import subprocess

from excavator_bags.bagio import open_bag, Types
from graph import fresh_domain, Listener, ROOT, ros_env, Script
from mcap.writer import Writer
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo

TOOLS = ROOT / 'tools' / 'foxglove'
CHECK = TOOLS / 'check_bag.mjs'
SHIPPED = sorted(p.parent for p in (ROOT / 'bags').glob('*/metadata.yaml'))
STATE_PUBLISHER = ROOT / 'scripts' / 'start_state_publisher.sh'
SIM_SECONDS = 1.5  # of sim time recorded: about 30 stereo images, 60 scans, 150 joint states


def make_layout():
    """tools/foxglove/make_layout.py, the generator of docs/foxglove_layout.json."""
    spec = importlib.util.spec_from_file_location('make_layout', TOOLS / 'make_layout.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def check_bag(path: Path, *args: str) -> dict:
    """check_bag.mjs's JSON report; its exit status is in report['rc']."""
    node = shutil.which('node')
    assert node, 'Node.js 20+ is needed for the Foxglove checks (the machine image has it)'
    assert (TOOLS / 'node_modules' / '@mcap' / 'core').is_dir(), \
        'tools/foxglove/node_modules is missing: run scripts/setup.sh (npm ci)'
    proc = subprocess.run([node, str(CHECK), str(path), '--json', *args], capture_output=True,
                          text=True, timeout=600, cwd=TOOLS)
    assert proc.returncode in (0, 1), f'check_bag could not read {path}:\n{proc.stderr}'
    report = json.loads(proc.stdout)
    report['rc'] = proc.returncode
    return report


def bag_info(path: Path) -> dict:
    proc = subprocess.run([str(ROOT / 'scripts' / 'bag_info.sh'), str(path), '--json'],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def assert_all_decoded_as_bag_info_counts(path: Path, report: dict) -> None:
    info = bag_info(path)
    failures = {t: r['firstError'] for t, r in report['topics'].items() if r['failed']}
    assert report['rc'] == 0 and report['failed'] == 0 and not failures, failures
    assert report['messages'] == info['message_count'] > 0
    assert {t: (r['schema'], r['messages']) for t, r in report['topics'].items()} == \
        {t['name']: (t['type'], t['count']) for t in info['topics']}
    assert all(r['decoded'] == r['messages'] for r in report['topics'].values())
    assert not report['notes'], report['notes']


@pytest.mark.parametrize('bag', SHIPPED, ids=[p.name for p in SHIPPED])
def test_every_shipped_bag_decodes_with_foxglove(bag):
    assert_all_decoded_as_bag_info_counts(bag, check_bag(bag))


def test_the_shipped_bags_are_all_checked():
    assert len(SHIPPED) >= 9 and {'demo_load_left', 'perception_left'} <= {
        p.name for p in SHIPPED}


@pytest.fixture(scope='module')
def recorded(tmp_path_factory):
    """A bag of a short graph run, recorded as a user records it (record_demo.sh --all)."""
    domain = fresh_domain()
    env = ros_env(domain)
    logs = tmp_path_factory.mktemp('foxglove_bag')
    listener = Listener('foxglove_bag_test', domain)
    listener.record(Clock, '/clock', QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    listener.record(CameraInfo, '/stereo/right/camera_info',
                    QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    scripts = [Script(['start_sim.sh'], env, logs / 'start_sim.log')]
    with_tf = STATE_PUBLISHER.exists()
    if with_tf:
        scripts.append(Script([STATE_PUBLISHER.name], env, logs / 'state_publisher.log'))
    out = logs / 'graph_run'
    try:
        listener.wait_for(lambda: listener.get('/stereo/right/camera_info'), 120.0,
                          'the first stereo pair\n' + scripts[0].output()[-3000:])
        rec = Script(['record_demo.sh', str(out), '--all'], env, logs / 'record.log')
        scripts.append(rec)
        wanted = ['/clock', '/joint_states', '/scan/upper', '/scan/lower',
                  '/stereo/left/image_raw', '/stereo/right/image_raw'] + (
                      ['/tf', '/tf_static', '/robot_description'] if with_tf else [])
        listener.wait_for(lambda: all(f'recording {t} ' in rec.output() for t in wanted), 60.0,
                          f'the recorder to subscribe to {wanted}\n{rec.output()[-3000:]}')
        start = listener.sim_now()
        listener.wait_sim(start + SIM_SECONDS, f'{SIM_SECONDS} s of sim time recorded')
        rc = rec.stop(signal.SIGINT)
        assert rc == 0, rec.output()[-3000:]
        yield out, wanted
    finally:
        listener.close()
        for s in reversed(scripts):
            s.stop(signal.SIGTERM)


def test_a_recorded_graph_bag_decodes_with_foxglove(recorded):
    out, wanted = recorded
    report = check_bag(out, '--sample', '3')
    print('\n' + '\n'.join(f'{t} {r["schema"]} {r["decoded"]}/{r["messages"]}'
                           for t, r in report['topics'].items()))
    assert_all_decoded_as_bag_info_counts(out, report)
    topics = report['topics']
    assert set(wanted) <= set(topics), sorted(topics)
    assert topics['/stereo/left/image_raw']['schema'] == 'sensor_msgs/msg/Image'
    if '/tf' in wanted:
        assert topics['/tf']['schema'] == topics['/tf_static']['schema'] == \
            'tf2_msgs/msg/TFMessage'
        assert topics['/robot_description']['schema'] == 'std_msgs/msg/String'
    # The layout's panels expect these types where the bag has the topics.
    layout = make_layout().TOPICS
    assert {t: topics[t]['schema'] for t in layout if t in topics} == {
        t: layout[t] for t in layout if t in topics}
    # Foxglove decodes the same values as the project's own reader (rosbags, bagio).
    with open_bag(out) as bag:
        for topic in ('/joint_states', '/scan/upper', '/stereo/left/image_raw'):
            # (Best-effort images can be few on a busy machine: at least one, up to 3.)
            ours = [bag.deserialize(m) for m in bag.messages([topic])][:3]
            theirs = [s['message'] for s in topics[topic]['samples']]
            assert len(theirs) == len(ours) >= 1
            for a, b in zip(ours, theirs):
                assert b['header']['stamp'] == {'sec': a.header.stamp.sec,
                                                'nanosec': a.header.stamp.nanosec}
                assert b['header']['frame_id'] == a.header.frame_id
                if topic == '/joint_states':
                    assert b['name'] == list(a.name) and b['position'] == list(a.position)
                elif topic == '/scan/upper':
                    assert b['range_max'] == a.range_max
                    assert b['ranges']['length'] == len(a.ranges)  # shortened in the report
                else:
                    assert (b['width'], b['height'], b['encoding'], b['step']) == \
                        (a.width, a.height, a.encoding, a.step)
                    assert b['data']['length'] == len(a.data) == a.step * a.height


def _joint_state_bytes() -> list:
    with open_bag(ROOT / 'bags' / 'synthetic_load_left') as bag:
        return [m.data for m in bag.messages(['/joint_states'])][:20]


def test_a_schema_that_does_not_fit_the_messages_fails(tmp_path):
    """Joint states on a channel that claims std_msgs/String: the String 'decodes' (CDR
    ignores what is left over), so the checker must see the unread bytes."""
    types = Types()
    path = tmp_path / 'wrong.mcap'
    with open(path, 'wb') as f:
        w = Writer(f)
        w.start(profile='ros2', library='test_foxglove_decoders')
        ids = {}
        for topic, msgtype in (('/right', 'sensor_msgs/msg/JointState'),
                               ('/wrong', 'std_msgs/msg/String')):
            text, _ = types.msgdef(types.ensure(msgtype))
            sid = w.register_schema(name=msgtype, encoding='ros2msg', data=text.encode())
            ids[topic] = w.register_channel(topic=topic, message_encoding='cdr', schema_id=sid)
        for i, raw in enumerate(_joint_state_bytes()):
            for topic in ids:
                w.add_message(ids[topic], log_time=i, data=raw, publish_time=i)
        w.finish()
    report = check_bag(path)
    assert report['rc'] == 1 and report['failed'] == 20
    right, wrong = report['topics']['/right'], report['topics']['/wrong']
    assert right['decoded'] == right['messages'] == 20 and right['failed'] == 0
    assert wrong['failed'] == wrong['messages'] == 20 and wrong['decoded'] == 0
    assert 'left unread' in wrong['firstError']


def test_a_killed_recording_is_read_up_to_where_it_ends(tmp_path):
    """An MCAP cut short (no summary, no footer) is read record by record, with a note, and
    yields exactly the messages that bagio recovers from it."""
    src = ROOT / 'bags' / 'demo_load_left' / 'demo_load_left.mcap'
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(src.read_bytes()[:int(src.stat().st_size * 0.6)])
    report = check_bag(cut)
    assert report['rc'] == 0 and report['failed'] == 0
    assert list(report['files'].values()) == ['streamed']
    assert any('without a footer' in n for n in report['notes']), report['notes']
    with open_bag(cut) as bag:
        recovered = {t: i.count for t, i in bag.topics.items()}
        assert bag.notes  # bagio says it recovered the file
    assert {t: r['messages'] for t, r in report['topics'].items()} == recovered
    assert 0 < report['messages'] < sum(t['count'] for t in bag_info(
        src.parent)['topics'])


def test_the_layout_in_docs_is_the_generators_output():
    gen = make_layout()
    assert (ROOT / 'docs' / 'foxglove_layout.json').read_text() == gen.text(), \
        'docs/foxglove_layout.json is stale: run .venv/bin/python tools/foxglove/make_layout.py'


def test_the_layout_shows_the_graphs_topics_and_fields():
    gen = make_layout()
    data = json.loads((ROOT / 'docs' / 'foxglove_layout.json').read_text())
    used = gen.referenced(data)
    assert used['topics'] == set(gen.TOPICS)
    types = Types()
    for topic, field in sorted(used['fields']):
        msgtype = types.ensure(gen.TOPICS[topic])
        assert field in [name for name, _ in types.store.fielddefs[msgtype][1]], (topic, field)
    # A 3-D panel with the robot model, two images, two plots; the tree holds exactly those.
    panels = set(data['configById'])
    assert {p.split('!')[0] for p in panels} == {'3D', 'Image', 'Plot'} and len(panels) == 5

    def leaves(node):
        return {node} if isinstance(node, str) else leaves(node['first']) | leaves(
            node['second'])
    assert leaves(data['layout']) == panels
    robot = data['configById']['3D!excavator']['layers']['robot']
    assert (robot['layerId'], robot['topic']) == ('foxglove.Urdf', '/robot_description')
