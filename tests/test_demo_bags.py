"""The shipped operator demonstrations bags/demo_{load,return}_{left,right}.

Made by scripts/make_demo_bags.sh (see bags/README.md): the real simulator and control, the
real recorder, and the scripted operator driving through /teleop/command: for each side the
load, then (the arm held over the bed) the return. First the bags themselves, read with bagio
and scripts/bag_info.sh: topics, counts, markers, the load delivered into the truck and left
there. Then what they are for: scripts/start_planner.sh learns load_<side> and return_<side>
from them through /dmp_planner/learn_from_bag (beside scripts/start_sim.sh for /clock), and a
plan with a demonstration's own start and goal reproduces it within 1 cm.
"""
import json
import math
import re
import signal
import subprocess

from excavator_bags.bagio import open_bag
from excavator_description.kinematics import ExcavatorKinematics
from excavator_dmp_planner.demo import preprocess
from excavator_dmp_planner.demo_bag import read_demo
from excavator_dmp_planner.planner import PlannerConfig
from excavator_interfaces.srv import LearnFromBag, PlanLoad
from graph import fresh_domain, Listener, ROOT, ros_env, Script
import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

SIDES = ('left', 'right')
DEMOS = [(task, side) for task in ('load', 'return') for side in SIDES]
BAGS = {demo: ROOT / 'bags' / f'demo_{demo[0]}_{demo[1]}' for demo in DEMOS}
IDS = [f'{task}_{side}' for task, side in DEMOS]
TOPICS = {'/clock', '/joint_states', '/sim/payload', '/teleop/command',
          '/effort_controller/commands', '/demo/marker'}
# The simulator clamps joint speeds to these [rad/s] (swing, boom, stick, bucket).
SIM_SPEED_LIMITS = np.array([1.187, 0.70, 0.90, 1.40])
KIN = ExcavatorKinematics()


def _messages(demo, topic):
    with open_bag(BAGS[demo], recover=False) as bag:
        return [(m.timestamp * 1e-9, bag.deserialize(m)) for m in bag.messages([topic])]


@pytest.mark.parametrize('demo', DEMOS, ids=IDS)
def test_bag_info_lists_the_recorded_topics_and_counts(demo):
    out = subprocess.run([str(ROOT / 'scripts' / 'bag_info.sh'), str(BAGS[demo]), '--strict',
                          '--json'], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    info = json.loads(out.stdout)
    counts = {t['name']: t['count'] for t in info['topics']}
    print(f'\n{demo}: {info["duration_s"]:.1f} s, {info["message_count"]} messages, '
          f'{sum(f["bytes"] for f in info["files"]) / 1024:.0f} KiB: {counts}')
    assert set(counts) == TOPICS
    assert info['compression'] == 'zstd' and info['storage'] == 'mcap'
    assert sum(f['bytes'] for f in info['files']) <= 5 * 1024 * 1024
    assert not info['notes']
    duration = info['duration_s']
    assert 8.0 <= duration <= 30.0
    # 100 Hz of sim time for the clock and the joint states, one command per joint state (a
    # few skipped on a busy machine), the operator's 100 Hz while it drives, payload at 10 Hz.
    assert counts['/clock'] >= 95 * duration
    assert counts['/joint_states'] >= 90 * duration
    assert counts['/effort_controller/commands'] >= 0.85 * counts['/joint_states']
    assert counts['/teleop/command'] >= 500
    assert counts['/sim/payload'] >= 9 * duration
    assert counts['/demo/marker'] == 2


@pytest.mark.parametrize('demo', DEMOS, ids=IDS)
def test_the_markers_open_and_close_the_recording(demo):
    markers = _messages(demo, '/demo/marker')
    assert [m.data for _, m in markers] == ['start', 'stop']
    with open_bag(BAGS[demo], recover=False) as bag:
        start, end = bag.start_ns * 1e-9, bag.end_ns * 1e-9
    assert markers[0][0] - start < 0.5 and end - markers[1][0] < 1.0
    # The operator moves only after the start and is done before the stop.
    commands = _messages(demo, '/teleop/command')
    moving = [t for t, m in commands if np.any(np.abs(m.velocity) > 1e-3)]
    assert markers[0][0] < commands[0][0] and moving[-1] < markers[1][0] - 1.0
    # Every command is in the bag: the first comes before the arm moves.
    rec = read_demo(str(BAGS[demo]), kinematics=KIN)
    speed = np.linalg.norm(np.gradient(rec.task[:, :3], rec.t, axis=0), axis=1)
    assert commands[0][0] < rec.t[int(np.argmax(speed > 0.01))]


@pytest.mark.parametrize('demo', DEMOS, ids=IDS)
def test_the_load_goes_from_the_bucket_into_the_truck_and_stays(demo):
    payload = [m for _, m in _messages(demo, '/sim/payload')]
    first, last = payload[0], payload[-1]
    print(f'\n{demo}: first {first.in_bucket}/{first.total} in the bucket; last: '
          f'{last.in_truck} in the truck, {last.in_bucket} in the bucket, {last.spilled} '
          f'spilled, {last.in_flight} in flight')
    assert first.total == last.total >= 100
    if demo[0] == 'load':
        assert first.in_bucket == first.total
    else:                      # the return starts where the load ended: the bucket empty
        assert first.in_bucket == 0 and first.in_truck >= 0.9 * first.total
    assert last.in_truck >= 0.9 * last.total
    assert last.spilled == 0


@pytest.mark.parametrize('demo', DEMOS, ids=IDS)
def test_the_operator_drove_in_task_space_within_the_machine_limits(demo):
    task, side = demo
    commands = _messages(demo, '/teleop/command')
    assert {m.mode for _, m in commands} == {'task'}
    for t, m in commands:
        # (a bagio message, not an rclpy one: excavator_common.timeutil.stamp_s refuses it)
        stamp = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
        assert abs(stamp - t) < 0.1, 'commands are stamped with sim time'
        assert np.all(np.isfinite(m.velocity))
    rec = read_demo(str(BAGS[demo]), kinematics=KIN)
    qd = np.gradient(rec.joints, rec.t, axis=0)
    assert np.all(np.abs(qd).max(axis=0) < 0.95 * SIM_SPEED_LIMITS)
    start, end = rec.task[0], rec.task[-1]
    over_bed = (start if task == 'return' else end)
    assert 4.6 <= over_bed[2] <= 4.9 and 0.6 <= over_bed[3] <= 0.9
    assert over_bed[1] > 4.5 if side == 'left' else over_bed[1] < -4.5
    if task == 'load':
        assert np.allclose(start, [7.0, 0.0, 2.95, 3.1], atol=0.03)
    else:                      # back at the dig pose, the bucket opened for the next cut
        assert np.allclose(end[:3], [7.0, 0.0, 2.95], atol=0.1) and 2.1 <= end[3] <= 2.35


# --- learning and planning over DDS ------------------------------------------------------------
@pytest.fixture(scope='module')
def planner(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('demo_bags')
    domain = fresh_domain()
    env = ros_env(domain)
    sim = Script(['start_sim.sh', '--no-stereo', '--no-lasers'], env, tmp / 'sim.log')
    plan = Script(['start_planner.sh', '--library', str(tmp / 'library')], env,
                  tmp / 'planner.log')
    listener = Listener('demo_bags_test', domain)
    listener.record(JointState, '/joint_states',
                    QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE), keep=5)
    try:
        listener.wait_for(lambda: listener.get('/joint_states'), 90.0, 'the simulator')
        yield {'listener': listener, 'learned': {}}
    finally:
        listener.close()
        for script in (plan, sim):
            rc = script.stop(signal.SIGTERM)
            assert rc in (0, -15, 143), f'{script.log_path.name} ended {rc}:\n{script.output()}'


@pytest.mark.parametrize('demo', DEMOS, ids=IDS)
def test_learn_from_bag_fits_the_demonstration(planner, demo):
    name = f'{demo[0]}_{demo[1]}'
    req = LearnFromBag.Request(bag_path=str(BAGS[demo]), name=name, topic='')
    res = planner['listener'].call(LearnFromBag, '/dmp_planner/learn_from_bag', req, 60.0)
    print(f'\n{name}: {res.message} (fit_rms {res.fit_rms * 1000:.2f} mm)')
    assert res.success, res.message
    assert res.samples >= 800
    assert 0.0 < res.fit_rms <= 0.01
    planner['learned'][demo] = res.fit_rms


@pytest.mark.parametrize('demo', DEMOS, ids=IDS)
def test_the_learned_primitive_reproduces_the_demonstration(planner, demo):
    """The plan with the demo's start and goal (as learning sees it), sample by sample in time
    until the DMP hands over to the finishing blend (the last finish_time of the plan, which
    ends it at the goal while the demonstration still settles): within 1 cm RMS. Where the
    planner slowed the plan down (a longer tau: the same path, later), the times are stretched
    by the factor it states; it may slow a plan by at most 15 % (the operator stayed near the
    limits)."""
    if demo not in planner['learned']:
        pytest.skip(f'{demo} was not learned')
    side = demo[1]
    raw = read_demo(str(BAGS[demo]), kinematics=KIN)
    rec = preprocess(raw.t, raw.task)
    req = PlanLoad.Request(primitive=f'{demo[0]}_{side}', use_start=True,
                           start=np.asarray(rec.pos[0], dtype=float), use_goal=True,
                           goal=np.asarray(rec.pos[-1], dtype=float),
                           bucket_empty=demo[0] == 'return')
    res = planner['listener'].call(PlanLoad, '/dmp_planner/plan_load', req, 30.0)
    assert res.success, res.message
    slowed = re.search(r'slowed down ([0-9.]+)x', res.message)
    factor = float(slowed.group(1)) if slowed else 1.0
    assert factor <= 1.15, res.message
    n = len(res.trajectory.time_from_start)
    pos = np.asarray(res.trajectory.positions).reshape(n, 4)
    demo = rec

    def compare(k: float):
        """Errors against the demonstration with the plan's times divided by k."""
        t = np.asarray(res.trajectory.time_from_start) / k
        part = demo.t <= t[-1] - PlannerConfig().finish_time / k
        planned = np.column_stack([np.interp(demo.t, t, pos[:, j]) for j in range(4)])[part]
        err = np.linalg.norm(planned[:, :3] - demo.pos[part, :3], axis=1)
        return err, planned[:, 3] - demo.pos[part, 3], part.mean()
    # The message rounds the factor to 0.01: at 3 m/s that alone is centimetres by the end, so
    # the factor is taken within +-0.005 of the stated one (no slow-down: exactly 1).
    ks = np.linspace(factor - 0.005, factor + 0.005, 21) if slowed else [1.0]
    err, dq, share = min((compare(k) for k in ks), key=lambda e: np.mean(e[0] ** 2))
    assert share > 0.7
    rms = float(np.sqrt(np.mean(err ** 2)))
    pitch = float(np.sqrt(np.mean(dq ** 2)))
    print(f'\n{side}: {res.message}; reproduction RMS {rms * 1000:.2f} mm (max '
          f'{err.max() * 1000:.1f} mm), pitch RMS {math.degrees(pitch):.2f} deg over '
          f'{demo.duration:.2f} s')
    assert rms <= 0.01
    assert pitch <= 0.02


# --- the dig (issue 12): bags/demo_dig --------------------------------------------------------
DIG = ROOT / 'bags' / 'demo_dig'
NOMINAL_BUCKET_KG = 1600.0   # 1.0 m^3 at 1600 kg/m^3


def _dig_messages(topic):
    with open_bag(DIG, recover=False) as bag:
        return [(m.timestamp * 1e-9, bag.deserialize(m)) for m in bag.messages([topic])]


def test_the_dig_bag_holds_its_topics_and_is_small():
    out = subprocess.run([str(ROOT / 'scripts' / 'bag_info.sh'), str(DIG), '--strict',
                          '--json'], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    info = json.loads(out.stdout)
    counts = {t['name']: t['count'] for t in info['topics']}
    assert set(counts) == (TOPICS | {'/sim/soil'})
    assert info['compression'] == 'zstd' and sum(f['bytes'] for f in info['files']) <= 5 << 20
    assert counts['/sim/soil'] >= 9 * info['duration_s']
    assert [m.data for _, m in _dig_messages('/demo/marker')] == ['start', 'stop']


def test_the_dig_fills_the_bucket_from_the_pile_and_loses_nothing():
    soil = [m for _, m in _dig_messages('/sim/soil')]
    first, last = soil[0], soil[-1]
    print(f'\ndig: the bucket {first.bucket_kg:.0f} -> {last.bucket_kg:.0f} kg (fill factor '
          f'{last.bucket_kg / NOMINAL_BUCKET_KG:.2f}), dug {last.dug_kg:.0f} kg, spilled '
          f'{last.spilled_kg:.0f} kg, the pile {first.pile_kg:.0f} -> {last.pile_kg:.0f} kg')
    assert first.bucket_kg == 0.0 and first.dug_kg == 0.0
    assert 0.9 * NOMINAL_BUCKET_KG <= last.bucket_kg <= 1.2 * NOMINAL_BUCKET_KG
    assert last.spilled_kg <= 0.02 * last.dug_kg
    for m in soil:
        parts = m.pile_kg + m.bucket_kg + m.truck_kg + m.spilled_kg + m.in_flight_kg
        assert parts == pytest.approx(m.total_kg, rel=1e-9)
        assert m.total_kg == pytest.approx(first.total_kg)
    # What left the pile is in the bucket, spilled, or fell back onto the pile and merged.
    assert first.pile_kg - last.pile_kg <= last.dug_kg + 1e-6


def test_the_dig_goes_from_the_entry_into_the_pile_and_ends_where_the_load_starts():
    rec = read_demo(str(DIG), kinematics=KIN)
    start, end = rec.task[0], rec.task[-1]
    assert abs(start[3] - 1.2) < 0.02                      # teeth down at the entry
    assert np.allclose(end, [7.0, 0.0, 2.95, 3.1], atol=0.06)  # the load's start
    tip_z = rec.task[:, 2] - 1.5 * np.sin(rec.task[:, 3])  # the tip below the pivot
    assert tip_z.min() < 0.9                               # into the face (0.9 m high there)
    qd = np.gradient(rec.joints, rec.t, axis=0)
    assert np.all(np.abs(qd).max(axis=0) < 0.95 * SIM_SPEED_LIMITS)


def test_dig_is_learned_from_the_shipped_bag_and_reproduces_it(planner):
    """learn_from_bag over DDS gives `dig`; a plan from the demonstration's start to its goal
    follows the demonstrated path within 2 cm RMS (the DMP's fit of a 13 s dig with its
    penetration, drag and curl), and the cut's deepest point within 3 cm."""
    req = LearnFromBag.Request(bag_path=str(DIG), name='dig', topic='')
    res = planner['listener'].call(LearnFromBag, '/dmp_planner/learn_from_bag', req, 60.0)
    print(f'\ndig: {res.message}')
    assert res.success, res.message
    assert 0.0 < res.fit_rms <= 0.015
    raw = read_demo(str(DIG), kinematics=KIN)
    rec = preprocess(raw.t, raw.task)
    req = PlanLoad.Request(primitive='dig', use_start=True, start=np.asarray(rec.pos[0]),
                           use_goal=True, goal=np.asarray(rec.pos[-1]), bucket_empty=True)
    res = planner['listener'].call(PlanLoad, '/dmp_planner/plan_load', req, 30.0)
    assert res.success, res.message
    n = len(res.trajectory.time_from_start)
    pos = np.asarray(res.trajectory.positions).reshape(n, 4)
    # Compare along the path (the planner may retime it): each demonstrated point to the
    # nearest planned one, in x, y, z.
    d = np.linalg.norm(rec.pos[:, None, :3] - pos[None, ::2, :3], axis=2).min(axis=1)
    rms = float(np.sqrt(np.mean(d ** 2)))
    tip = lambda p: p[:, 2] - 1.5 * np.sin(p[:, 3])  # noqa: E731
    print(f'dig plan: {res.message}; path RMS {rms * 1000:.1f} mm, deepest tip '
          f'{tip(pos).min():.3f} m against {tip(rec.pos).min():.3f} m')
    assert rms <= 0.02
    assert abs(tip(pos).min() - tip(rec.pos).min()) <= 0.03
