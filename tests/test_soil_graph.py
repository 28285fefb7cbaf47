"""The simulator with the soil pile, as a user starts it: scripts/start_sim.sh --pile, real DDS.

/sim/soil carries the masses at 10 Hz of sim time and they add up; the lasers see the pile; the
stereo process builds its scene with the pile from the render state and shows it; a reset
restores the pile. Rates and waits are in sim time.
"""
import math
import signal

from excavator_common.timeutil import stamp_s
from excavator_interfaces.msg import SoilStatus
from excavator_sim.scene import Scene, SceneConfig
from excavator_sim.soil import make_pile, SoilConfig
from graph import fresh_domain, Listener, ros_env, Script
import mujoco
import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, JointState, LaserScan
from std_srvs.srv import Trigger

RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
SENSOR_DEEP = QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT)
PILE = (8.5, -3.0)
PILE_KG = SoilConfig().pile_mass   # [kg] sim.yaml's pile_mass is the same default


@pytest.fixture(scope='module')
def sim(tmp_path_factory):
    domain = fresh_domain()
    env = ros_env(domain)
    log = tmp_path_factory.mktemp('soil') / 'start_sim.log'
    script = Script(['start_sim.sh', '--pile', str(PILE[0]), str(PILE[1])], env, log)
    listener = Listener('soil_test', domain)
    listener.record(Clock, '/clock', RELIABLE, keep=100)
    listener.record(SoilStatus, '/sim/soil', RELIABLE, keep=200)
    listener.record(JointState, '/joint_states', RELIABLE, keep=200)
    listener.record(LaserScan, '/scan/low', SENSOR_DEEP, keep=20)
    listener.record(Image, '/stereo/left/image_raw', SENSOR_DEEP, keep=3)
    try:
        listener.wait_for(lambda: len(listener.get('/stereo/left/image_raw')) > 0, 120.0,
                          'the first stereo image (is the simulator starting?)\n'
                          + script.output()[-3000:])
        yield script, listener
    finally:
        listener.close()
        rc = script.stop(signal.SIGTERM)
        assert rc in (0, 143), f'start_sim.sh ended with {rc}:\n{script.output()[-3000:]}'


def _accounts(msg: SoilStatus) -> float:
    return msg.pile_kg + msg.bucket_kg + msg.truck_kg + msg.spilled_kg + msg.in_flight_kg


def test_sim_soil_carries_the_masses_at_10_hz_and_they_add_up(sim):
    _, listener = sim
    listener.wait_for(lambda: len(listener.get('/clock')) > 0, 30.0, '/clock')
    listener.clear('/sim/soil')
    start = listener.sim_now()
    listener.wait_sim(start + 2.0, '2 s of sim time')
    msgs = listener.get('/sim/soil')
    stamps = [stamp_s(m.header.stamp) for m in msgs]
    assert len(msgs) >= 15
    rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
    assert rate == pytest.approx(10.0, rel=0.05)
    for m in msgs:
        assert m.header.frame_id == 'world'
        assert m.total_kg == pytest.approx(PILE_KG)
        assert _accounts(m) == pytest.approx(m.total_kg, rel=1e-9)
    assert msgs[-1].pile_kg == pytest.approx(PILE_KG)
    assert msgs[-1].bucket_kg == 0.0  # the bucket starts empty with a pile


def test_the_low_laser_sees_the_pile_where_it_is(sim):
    """The low laser scans 1.1 m above the ground: its echoes towards the pile lie on the pile's
    surface at that height (the pile's field, built here from the same parameters)."""
    _, listener = sim
    listener.wait_for(lambda: len(listener.get('/scan/low')) > 0, 30.0, '/scan/low')
    scan = listener.get('/scan/low')[-1]
    joints = listener.get('/joint_states')[-1]
    model = Scene(SceneConfig(n_particles=0, settle_time=0.0))
    model.data.qpos[model.qadr] = joints.position
    mujoco.mj_kinematics(model.model, model.data)
    site = model.model.site('laser_low').id
    pos, rot = model.data.site_xpos[site], model.data.site_xmat[site].reshape(3, 3)
    r = np.asarray(scan.ranges, dtype=float)
    a = scan.angle_min + np.arange(len(r)) * scan.angle_increment
    ok = np.isfinite(r)
    pts = pos + np.stack([r[ok] * np.cos(a[ok]), r[ok] * np.sin(a[ok]),
                          np.zeros(ok.sum())], 1) @ rot.T
    pile = make_pile(SoilConfig(pile_xy=PILE, pile_half_size=4.5))
    near = np.hypot(pts[:, 0] - PILE[0], pts[:, 1] - PILE[1]) < 4.0
    assert near.sum() > 20, 'no echo from the pile'
    # Each echo lies where the pile's surface passes the scan's height (within a cell's slope).
    surface = np.array([pile.surface(x, y) for x, y in pts[near, :2]])
    assert np.abs(surface - pos[2]).max() < 0.15
    assert np.median(np.abs(surface - pos[2])) < 0.06


def test_the_stereo_camera_shows_the_pile(sim):
    """The stereo process built its scene with the pile (the render state's soil block): the
    pixels where the pile's top projects have the soil's colour, not the ground's."""
    script, listener = sim
    assert 'the pile at (8.50, -3.00) m' in script.output()
    image = listener.get('/stereo/left/image_raw')[-1]
    px = np.frombuffer(bytes(image.data), np.uint8).reshape(image.height, image.width, 3)
    # Render the same view here with and without the pile; the pile's pixels must match the
    # render with it far better than the one without.
    joints = listener.get('/joint_states')[-1]
    from excavator_sim.sensors import StereoRig
    errors = []
    for soil in (SoilConfig(pile_xy=PILE, pile_half_size=4.5), None):
        scene = Scene(SceneConfig(n_particles=150 if soil else 0, settle_time=0.0,
                                  fill=soil is None, soil=soil))
        scene.data.qpos[scene.qadr] = joints.position
        mujoco.mj_kinematics(scene.model, scene.data)
        mujoco.mj_camlight(scene.model, scene.data)
        rig = StereoRig(scene.model, image.width, image.height)
        try:
            left, _ = rig.render(scene.data, upload_hfields=True)
        finally:
            rig.close()
        errors.append(float(np.abs(left.astype(int) - px.astype(int)).mean()))
    assert errors[0] < 0.5 * errors[1], errors


def test_reset_restores_the_pile(sim):
    _, listener = sim
    answer = listener.call(Trigger, '/mujoco_sim/reset', Trigger.Request())
    assert answer.success and 'the pile restored' in answer.message
    listener.clear('/sim/soil')
    listener.wait_for(lambda: len(listener.get('/sim/soil')) > 2, 30.0, '/sim/soil after reset')
    msg = listener.get('/sim/soil')[-1]
    assert msg.pile_kg == pytest.approx(PILE_KG) and msg.dug_kg == 0.0
    assert math.isfinite(msg.total_kg)
