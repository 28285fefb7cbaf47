"""The collision core against MuJoCo's own kinematics and distances (mj_geomDistance)."""
import math

from excavator_description import paths
from excavator_description.collision import (Box, Cylinder, geom_spheres, MachineCollision,
                                             TruckGeometry)
from excavator_description.kinematics import ExcavatorKinematics, JOINT_NAMES
import mujoco
import numpy as np
import pytest


@pytest.fixture(scope='module')
def mc():
    return MachineCollision()


@pytest.fixture(scope='module')
def scene():
    m = mujoco.MjModel.from_xml_path(str(paths.scene_path()))
    return m, mujoco.MjData(m)


def _random_joints(rng, n):
    kin = ExcavatorKinematics()
    lo = np.where(np.isfinite(kin.lower), kin.lower, -math.pi)
    hi = np.where(np.isfinite(kin.upper), kin.upper, math.pi)
    return rng.uniform(lo, hi, size=(n, 4))


def _place(scene, q, truck=None):
    m, d = scene
    for name, v in zip(JOINT_NAMES, q):
        d.qpos[m.joint(name).qposadr[0]] = v
    if truck is not None:
        x, y, yaw = truck
        mid = m.body('truck').mocapid[0]
        d.mocap_pos[mid] = [x, y, 0.0]
        d.mocap_quat[mid] = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
    mujoco.mj_kinematics(m, d)


def test_body_poses_match_mujoco(mc, scene):
    m, d = scene
    rng = np.random.default_rng(1)
    Q = _random_joints(rng, 50)
    pos, rot = mc.body_poses(Q)
    for n, q in enumerate(Q):
        _place(scene, q)
        for i, name in enumerate(mc.body_names):
            bid = m.body(name).id
            np.testing.assert_allclose(pos[n, i], d.xpos[bid], atol=1e-9)
            np.testing.assert_allclose(rot[n, i], d.xmat[bid].reshape(3, 3), atol=1e-9)


@pytest.mark.parametrize('kind,size,reach', [
    (mujoco.mjtGeom.mjGEOM_BOX, [0.78, 0.6, 0.04], 0.081),     # a plate
    (mujoco.mjtGeom.mjGEOM_BOX, [1.9, 1.35, 0.55], 0.075),     # a thick box: its surface
    (mujoco.mjtGeom.mjGEOM_CAPSULE, [0.3, 1.5, 0.0], 0.31),
])
def test_spheres_cover_the_geom(kind, size, reach):
    """Every point of the geom's surface is inside some sphere (random surface points)."""
    c, r = geom_spheres(kind, np.array(size), 0.1)
    rng = np.random.default_rng(2)
    size = np.asarray(size)
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        p = rng.uniform(-size, size, size=(4000, 3))
        axis = rng.integers(0, 3, 4000)
        p[np.arange(4000), axis] = np.sign(rng.uniform(-1, 1, 4000)) * size[axis]
    else:
        u = rng.normal(size=(4000, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        p = u * size[0]
        p[:, 2] += rng.uniform(-size[1], size[1], 4000)
    d = np.linalg.norm(p[:, None, :] - c[None], axis=2) - r[None]
    assert np.all(np.min(d, axis=1) <= 1e-12)
    # ... and the cover does not reach far: no sphere is larger than the expected one at
    # 0.1 m spacing.
    assert np.max(r) <= reach


def test_clearance_to_the_truck_is_conservative_and_close(mc, scene):
    """Random poses and truck placements: ours is never above MuJoCo's distance, and within
    the cover's reach below it."""
    m, d = scene
    truck = TruckGeometry()
    rng = np.random.default_rng(3)
    machine = [g for g in range(m.ngeom) if m.body(m.geom_bodyid[g]).name in mc.body_names
               and m.geom(g).name in mc.geom_names]
    truck_geoms = [g for g in range(m.ngeom) if m.body(m.geom_bodyid[g]).name == 'truck']
    worse = []
    checked = 0
    for _ in range(300):
        q = _random_joints(rng, 1)[0]
        pose = (rng.uniform(-1, 3), rng.choice([-1, 1]) * rng.uniform(4.5, 7.5),
                rng.uniform(-0.4, 0.4))
        _place(scene, q, pose)
        truth = min(mujoco.mj_geomDistance(m, d, a, b, 2.0, None)
                    for a in machine for b in truck_geoms)
        ours = mc.clearance(q[None], truck.boxes(*pose), near=2.0).distance
        if truth >= 2.0:
            assert ours >= 1.2 or not math.isfinite(ours) or ours <= truth
            continue
        checked += 1
        if truth < 0.0:
            # Overlap: the sign is kept (a thick box's cover is its surface, so the depth of
            # an overlap is not).
            assert ours < 0.0, (q, pose, ours, truth)
            continue
        assert ours <= truth + 1e-6, (q, pose, ours, truth)
        worse.append(truth - ours)
    assert checked >= 20
    # The wheels are boxes here (their bounding boxes): up to about 0.15 m closer than the
    # cylinders; the plates' cover reaches 0.075 m out.
    assert max(worse) < 0.3 and np.median(worse) < 0.12, (max(worse), np.median(worse))


def test_cylinders_and_overlap(mc):
    q = np.array([[0.0, -0.6, 1.5, 2.2]])
    sp = mc.spheres(q)[0]
    tip = sp[np.argmax(sp[:, 0])]       # the farthest sphere out along x
    far = Cylinder('pole', tip[0] + 3.0, tip[1], 0.3, 6.0)
    assert mc.clearance(q, [far]).distance == math.inf     # beyond near: not resolved
    c = mc.clearance(q, [far], near=5.0)
    assert 2.0 < c.distance < 2.7 + 1e-9 and c.obstacle == 'pole'
    hit = Cylinder('person', tip[0], tip[1], 0.3, 8.0)
    c = mc.clearance(q, [hit])
    assert c.distance < 0.0 and c.body == 'bucket' and c.index == 0
    low = Cylinder('low', tip[0], tip[1], 0.3, 0.2)      # under the bucket
    assert mc.clearance(q, [low]).distance > 0.0
    assert mc.clearance(q, []).distance == math.inf


def test_segment_bound_catches_a_pass_between_samples(mc):
    """A swing that passes a pole between two samples: each sample is clear, the segment is
    not, and the bound says so."""
    swing = np.linspace(-0.6, 0.6, 3)
    Q = np.column_stack([swing, np.full(3, -0.6), np.full(3, 1.5), np.full(3, 2.2)])
    sp = mc.spheres(Q[1:2])[0]
    tip = sp[np.argmax(np.linalg.norm(sp[:, :2], axis=1))]
    pole = Cylinder('pole', tip[0], tip[1], 0.2, 8.0)
    samples = mc.clearance(Q[[0, 2]], [pole], near=5.0, between=False)
    assert samples.distance > 0.5
    assert mc.clearance(Q[[0, 2]], [pole], near=5.0).distance < 0.0
    fine = np.column_stack([np.linspace(-0.6, 0.6, 200), np.full(200, -0.6),
                            np.full(200, 1.5), np.full(200, 2.2)])
    assert mc.clearance(fine, [pole], near=5.0, between=False).distance < 0.0


def test_truck_boxes_follow_the_pose():
    truck = TruckGeometry()
    assert math.isclose(truck.wall_top, 2.5, abs_tol=1e-9)
    a = truck.boxes(0.0, 6.0, 0.0)
    b = truck.boxes(1.0, 6.0, math.pi / 2, wall_top=2.7)
    cab_a = next(x for x in a if x.name == 'truck cab')
    cab_b = next(x for x in b if x.name == 'truck cab')
    np.testing.assert_allclose(cab_a.center, [3.45, 6.0, 1.75], atol=1e-12)
    np.testing.assert_allclose(cab_b.center, [1.0, 6.0 + 3.45, 1.95], atol=1e-12)
    assert all(isinstance(x, Box) for x in a)
