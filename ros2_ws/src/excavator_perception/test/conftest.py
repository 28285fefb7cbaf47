"""Fixtures: the simulator's own scene and sensors make the test data (no ROS)."""
import math

from excavator_perception.laser import Beams, scan_beams
from excavator_perception.machine import MachineModel
from excavator_perception.truck import laser_config, stereo_config, TruckFitter
from excavator_perception.truck_model import TruckModel
from excavator_sim.scene import Scene, SceneConfig
from excavator_sim.sensors import LaserConfig, PlanarLaser
import numpy as np
import pytest


@pytest.fixture(scope='session')
def truck_model():
    return TruckModel()


@pytest.fixture(scope='session')
def machine():
    return MachineModel()


@pytest.fixture(scope='session')
def scene():
    return Scene(SceneConfig(n_particles=0, settle_time=0.0))


@pytest.fixture
def laser_fitter(truck_model):
    return TruckFitter(truck_model, laser_config(), 'lasers')


@pytest.fixture
def stereo_fitter(truck_model):
    return TruckFitter(truck_model, stereo_config(), 'stereo')


class Lasers:
    """The simulator's three lasers on a scene, turned into Beams as the node does."""

    def __init__(self, scene: Scene, machine: MachineModel, noise: float = 0.01):
        self.scene = scene
        self.machine = machine
        self.cfg = LaserConfig(noise_std=noise)
        self.lasers = {n: PlanarLaser(scene.model, f'laser_{n}', self.cfg, seed=i)
                       for i, n in enumerate(('upper', 'lower', 'low'))}

    def scan(self, truck, joints=None, drop=None):
        """Beams, eyes and points for a truck pose (x, y, yaw); `drop(points) -> mask` hides
        echoes (as an occluder would: those beams are removed)."""
        sc = self.scene
        if joints is not None:
            sc.data.qpos[sc.qadr] = joints
        sc.set_truck_pose(*truck)
        q = sc.joint_state()[0]
        self.machine.set_joints(q)
        beams, eyes = [], []
        for i, (name, laser) in enumerate(self.lasers.items()):
            laser._rng = np.random.default_rng(i)  # the same noise whatever ran before
            ranges = laser.scan(sc.data)
            origin, rot = self.machine.site_pose(f'laser_{name}')
            b = scan_beams(ranges, self.cfg.angle_min, self.cfg.angle_increment,
                           self.cfg.range_min, self.cfg.range_max, origin, rot)
            hide = self.machine.self_mask(b.points)
            if drop is not None:
                hide |= drop(b.points)
            keep = np.ones(len(b.ranges), dtype=bool)
            keep[np.nonzero(b.echo)[0][hide]] = False
            beams.append(Beams(0.0, name, b.origin, b.dirs[keep], b.ranges[keep],
                               b.echo[keep]))
            eyes.append((origin, origin[2]))
        points = np.concatenate([b.points for b in beams])
        return beams, eyes, points


@pytest.fixture(scope='session')
def lasers(scene, machine):
    return Lasers(scene, machine)


def pose_error(est, truth):
    """(position error [m], yaw error [rad]) of an Estimate against (x, y, yaw)."""
    dyaw = (est.yaw - truth[2] + math.pi) % (2.0 * math.pi) - math.pi
    return math.hypot(est.x - truth[0], est.y - truth[1]), abs(dyaw)


@pytest.fixture(scope='session')
def error():
    return pose_error
