"""Foxglove, live: scripts/start_foxglove.sh against the simulator, read by a real client.

The simulator's physics (start_sim.sh --no-stereo), the state publisher (/tf and
/robot_description) and the bridge (start_foxglove.sh --port 0: a free port, which its log names)
run as a user starts them, on a ROS domain of this module's own.
The client is tools/foxglove/live_client.mjs, built on Foxglove's own libraries (the protocol
client @foxglove/ws-protocol, the ros2msg parser and the CDR decoder the app uses). What it
decodes is compared with what this process receives over DDS: the same stamps must carry the
same values, and the schemas must be the ones a recorded bag carries.
"""
import json
import re
import shutil
import signal
import subprocess

from diagnostic_msgs.msg import DiagnosticArray
from excavator_bags.bagio import Types
from graph import DIAGNOSTICS_QOS, fresh_domain, Listener, node_diagnostics, ROOT, ros_env
from graph import Script
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

TOOLS = ROOT / 'tools' / 'foxglove'
CLIENT = TOOLS / 'live_client.mjs'
DEEP = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
LATCHED_TOPIC = '/foxglove_test/latched'
COUNT = 50  # messages of each topic the client decodes


def _ns(stamp) -> int:
    """A stamp (rclpy message or the client's JSON) in nanoseconds."""
    if isinstance(stamp, dict):
        return stamp['sec'] * 1_000_000_000 + stamp['nanosec']
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _node_tools() -> str:
    node = shutil.which('node')
    assert node, 'Node.js 20+ is needed for the Foxglove checks (the machine image has it)'
    assert (TOOLS / 'node_modules' / '@foxglove' / 'ws-protocol').is_dir(), \
        'tools/foxglove/node_modules is missing: run scripts/setup.sh (npm ci)'
    return node


def _client(url: str, *args: str, timeout: float = 120.0) -> dict:
    """Run the Node client to completion; its JSON report (it fails the test if it failed)."""
    proc = subprocess.run([_node_tools(), str(CLIENT), '--url', url, '--timeout',
                           str(int(timeout)), *args], capture_output=True, text=True,
                          timeout=timeout + 30.0, cwd=TOOLS)
    assert proc.stdout.strip(), f'live_client printed nothing (rc {proc.returncode}):\n' \
        f'{proc.stderr[-3000:]}'
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert proc.returncode == 0 and not report['errors'], \
        f'live_client failed (rc {proc.returncode}): {report["errors"]}\n{proc.stderr[-2000:]}'
    return report


@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    _node_tools()
    domain = fresh_domain()
    env = ros_env(domain)
    logs = tmp_path_factory.mktemp('foxglove_graph')
    listener = Listener('foxglove_test', domain)
    listener.record(Clock, '/clock', DEEP)
    listener.record(JointState, '/joint_states', DEEP)
    listener.record(String, LATCHED_TOPIC, LATCHED)
    listener.record(TFMessage, '/tf', DEEP)
    listener.record(String, '/robot_description', LATCHED)
    listener.record(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS, keep=200)
    # A latched topic of this test's own: the bridge must hand it to late clients too.
    latched = listener.node.create_publisher(String, LATCHED_TOPIC, LATCHED)
    latched.publish(String(data='published once, before any Foxglove client connected'))
    scripts = [Script(['start_sim.sh', '--no-stereo'], env, logs / 'start_sim.log'),
               Script(['start_foxglove.sh', '--port', '0'], env, logs / 'start_foxglove.log'),
               Script(['start_state_publisher.sh'], env, logs / 'state_publisher.log')]
    bridge = scripts[1]
    try:
        listener.wait_for(lambda: len(listener.get('/joint_states')) > 10, 90.0,
                          'joint states from the simulator\n' + scripts[0].output()[-3000:])
        wanted = ['/clock', '/joint_states', LATCHED_TOPIC, '/tf', '/diagnostics']
        listener.wait_for(lambda: all(f'advertised {t} ' in bridge.output() for t in wanted),
                          60.0, f'the bridge to advertise {wanted}\n{bridge.output()[-3000:]}')
        # The client's messages are compared with this process's over DDS: this process must
        # hear /tf before the client connects, or the first the client gets may have been
        # published before this subscription matched the state publisher (reliable delivery
        # keeps everything after the first one heard, in order).
        listener.wait_for(lambda: listener.get('/tf') and listener.get('/robot_description'),
                          60.0, '/tf and /robot_description over DDS\n'
                          + scripts[2].output()[-3000:])
        port = re.search(r'listening on ws://127\.0\.0\.1:(\d+)', bridge.output()).group(1)
        yield {'url': f'ws://127.0.0.1:{port}', 'listener': listener, 'bridge': bridge,
               'env': env}
    finally:
        listener.close()
        rcs = [s.stop(signal.SIGTERM) for s in reversed(scripts)]
        bridge_log = bridge.output()
        assert all(rc in (0, 143) for rc in rcs), (rcs, bridge_log[-3000:])
        assert 'foxglove_bridge: stopped; messages forwarded:' in bridge_log, bridge_log[-3000:]


@pytest.fixture(scope='module')
def live(graph):
    """COUNT messages of /joint_states and /clock (and /tf when present), decoded by Foxglove."""
    report = _client(graph['url'], '--topic', '/joint_states', '--topic', '/clock', '--count',
                     str(COUNT), '--topic', '/tf', '--topic', '/robot_description:1',
                     '--topic', '/diagnostics:3')
    # Whatever the client saw, this process has heard over DDS too by now: wait for the /clock
    # of the newest decoded message (an observation, not a sleep).
    newest = max(int(m['log_time']) for box in report['messages'].values() for m in box)
    listener = graph['listener']
    listener.wait_for(lambda: _ns(listener.get('/clock')[-1].clock) >= newest, 30.0,
                      'DDS to reach the sim time of the last message the client decoded')
    return report


def test_the_server_speaks_cdr_with_ros2msg_schemas_as_a_bag_does(graph, live):
    assert live['server']['name'] == 'excavator'
    assert 'time' in live['server']['capabilities']  # sim time: the clients follow /clock
    assert live['server']['supportedEncodings'] == ['cdr']
    types = Types()
    on_dds = dict(graph['listener'].node.get_topic_names_and_types())
    for topic, ch in live['channels'].items():
        assert ch['encoding'] == 'cdr' and ch['schemaEncoding'] == 'ros2msg', (topic, ch)
        assert [ch['schemaName']] == on_dds.get(topic), (topic, ch)
        if 'schema' in ch:  # the topics the client decoded: the very text a bag carries
            assert ch['schema'] == types.msgdef(types.ensure(ch['schemaName']))[0], topic
    assert not [t for t in live['channels'] if t in ('/rosout', '/parameter_events')]


def test_joint_states_decode_to_what_dds_carries(graph, live):
    got = live['messages']['/joint_states']
    assert len(got) == COUNT
    wire = {_ns(m.header.stamp): m for m in graph['listener'].get('/joint_states')}
    stamps = [_ns(m['message']['header']['stamp']) for m in got]
    assert stamps == sorted(set(stamps)), 'the client got joint states twice or out of order'
    for entry, stamp in zip(got, stamps):
        msg = entry['message']
        assert stamp in wire, f'joint state {stamp} ns reached Foxglove but not DDS'
        dds = wire[stamp]
        assert msg['name'] == list(dds.name)
        # Exactly the same doubles: JSON numbers round-trip a double both ways.
        for field in ('position', 'velocity', 'effort'):
            assert msg[field] == list(getattr(dds, field)), (stamp, field)
        assert entry['trailing_bytes'] <= 3  # at most the CDR padding to 4 bytes
        # Stamped with the receive time in sim time: at the message's own sim time or a
        # little after (a tick before, at most, if /clock was taken after the message).
        assert stamp - 10_000_000 <= int(entry['log_time']) <= stamp + 5_000_000_000, entry


def test_clock_messages_carry_their_own_time(graph, live):
    got = live['messages']['/clock']
    assert len(got) == COUNT
    wire = {_ns(m.clock) for m in graph['listener'].get('/clock')}
    values = [_ns(m['message']['clock']) for m in got]
    assert values == sorted(set(values))
    assert set(values) <= wire
    assert [int(m['log_time']) for m in got] == values


def test_tf_and_the_robot_description_decode_to_what_dds_carries(graph, live):
    got = live['messages']['/tf']
    assert len(got) == COUNT
    wire = {}
    for m in graph['listener'].get('/tf'):
        for t in m.transforms:
            wire[(t.child_frame_id, _ns(t.header.stamp))] = t
    for entry in got:
        for t in entry['message']['transforms']:
            key = (t['child_frame_id'], _ns(t['header']['stamp']))
            assert key in wire, f'{key} reached Foxglove but not DDS'
            dds = wire[key]
            assert t['header']['frame_id'] == dds.header.frame_id
            tr, rot = dds.transform.translation, dds.transform.rotation
            assert t['transform']['translation'] == {'x': tr.x, 'y': tr.y, 'z': tr.z}
            assert t['transform']['rotation'] == {'x': rot.x, 'y': rot.y, 'z': rot.z,
                                                  'w': rot.w}
    urdf = live['messages']['/robot_description'][0]['message']['data']
    assert urdf == graph['listener'].get('/robot_description')[-1].data
    assert urdf.lstrip().startswith('<?xml') and '<robot' in urdf


def test_diagnostics_reach_foxglove_and_report_the_bridge(graph, live):
    """/diagnostics: what the nodes report reaches a Foxglove client decoded; the bridge's own
    report times its forwarding and counts what it forwarded."""
    got = live['messages']['/diagnostics']
    assert len(got) == 3
    names = {s['name'] for m in got for s in m['message']['status']}
    assert names & {'mujoco_sim', 'state_publisher', 'foxglove_bridge'}, names
    listener = graph['listener']

    def newest():
        arrays = node_diagnostics(listener.get('/diagnostics'), 'foxglove_bridge',
                                  ('forward time per message', 'topics refused', 'forwarding'))
        return arrays[-1] if arrays else None
    listener.wait_for(lambda: newest() and 'p50 [ms]' in newest()[
        'forward time per message'][2], 30.0, "the bridge's forwarding on /diagnostics")
    d = newest()
    print(f"\nfoxglove_bridge /diagnostics: {d['forward time per message'][1]}; "
          f"{d['forwarding'][1]}")
    assert int(d['forwarding'][2]['forwarded']) > 0


def test_a_latched_topic_reaches_every_client_also_a_late_one(graph):
    """The first client's subscription gets the latched message from DDS; a second client,
    which joins while that subscription exists, gets it from the bridge's copy."""
    bridge = graph['bridge']
    seen = bridge.output().count(f'subscribed to {LATCHED_TOPIC} ')
    first = subprocess.Popen(
        [_node_tools(), str(CLIENT), '--url', graph['url'], '--topic', LATCHED_TOPIC,
         '--topic', '/joint_states', '--count', '100000', '--timeout', '120'],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=TOOLS)
    try:
        graph['listener'].wait_for(
            lambda: bridge.output().count(f'subscribed to {LATCHED_TOPIC} ') > seen, 60.0,
            f'the bridge to subscribe to {LATCHED_TOPIC} for the first client\n'
            + bridge.output()[-2000:])
        late = _client(graph['url'], '--topic', f'{LATCHED_TOPIC}:1', timeout=60.0)
    finally:
        first.terminate()
        first.wait(30)
    assert late['messages'][LATCHED_TOPIC][0]['message']['data'] == \
        'published once, before any Foxglove client connected'
    assert bridge.output().count(f'subscribed to {LATCHED_TOPIC} ') == seen + 1, \
        'the late client was served by a second ROS subscription, not by the copy'


def test_topics_nobody_watches_are_not_subscribed(graph, live):
    """On demand: when the clients leave, the bridge drops its ROS subscriptions again."""
    bridge = graph['bridge']
    graph['listener'].wait_for(
        lambda: 'unsubscribed from /joint_states: no client watches it' in bridge.output(),
        30.0, 'the bridge to drop /joint_states after its clients left\n'
        + bridge.output()[-2000:])
    assert 'subscribed to /scan/upper' not in bridge.output()  # never watched here


def test_the_script_refuses_bad_arguments_with_a_reason(graph):
    env = graph['env']
    for args, why in ((['--topics'], '--topics needs a topic'),
                      (['--bogus'], "unknown option '--bogus'")):
        proc = subprocess.run([str(ROOT / 'scripts' / 'start_foxglove.sh'), *args], env=env,
                              capture_output=True, text=True, timeout=60)
        assert proc.returncode == 2 and why in proc.stderr, (args, proc.stderr)
    # A bad pattern: the node says why and exits 2, before it listens.
    proc = subprocess.run([str(ROOT / 'scripts' / 'start_foxglove.sh'), '--port', '0',
                           '--topics', '/scan/(upper'], env=env, capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2 and 'not a regular expression' in proc.stderr, proc.stderr
