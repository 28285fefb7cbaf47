"""Camera model, image checks, SGBM and the stereo fit on the simulator's own renders."""
import math
from types import SimpleNamespace

from excavator_perception.stereo import camera_from_info, footprint_in_view, image_to_gray
from excavator_perception.stereo import MatcherConfig
from excavator_perception.stereo import stereo_cloud, StereoCamera, StereoMatcher
from excavator_perception.truck import pose_matrix
from excavator_sim.sensors import StereoRig
import numpy as np
import pytest

FX, CX, CY, B = 320.0, 319.5, 239.5, 0.5


def info(width=640, height=480, fx=FX, tx=0.0, cy=CY):
    return SimpleNamespace(width=width, height=height,
                           k=[fx, 0.0, CX, 0.0, fx, cy, 0.0, 0.0, 1.0],
                           p=[fx, 0.0, CX, tx, 0.0, fx, cy, 0.0, 0.0, 0.0, 1.0, 0.0])


def test_the_camera_model_comes_from_camera_info():
    cam, why = camera_from_info(info(), info(tx=-FX * B))
    assert why == 'ok'
    assert (cam.width, cam.height, cam.fx, cam.cx, cam.cy) == (640, 480, FX, CX, CY)
    assert cam.baseline == pytest.approx(B)


@pytest.mark.parametrize('left, right, words', [
    (info(), info(tx=FX * B), 'baseline'),
    (info(), info(), 'baseline'),
    (info(), info(width=320, tx=-FX * B), 'left camera_info is 640x480 but right is 320x480'),
    (info(fx=0.0), info(fx=0.0, tx=-1.0), 'fx'),
    (info(), info(cy=200.0, tx=-FX * B), 'not rectified'),
    (info(width=0), info(width=0, tx=-FX * B), 'empty'),
])
def test_contradicting_camera_info_is_refused_with_a_reason(left, right, words):
    cam, why = camera_from_info(left, right)
    assert cam is None
    assert words in why


def test_images_are_checked_and_converted():
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (4, 5, 3), dtype=np.uint8)
    gray, out, why = image_to_gray('rgb8', 5, 4, 15, rgb.tobytes())
    assert why == 'ok' and gray.shape == (4, 5)
    np.testing.assert_array_equal(out, rgb)
    g2, out2, _ = image_to_gray('bgr8', 5, 4, 15, rgb[:, :, ::-1].tobytes())
    np.testing.assert_array_equal(g2, gray)
    padded = np.zeros((4, 16), np.uint8)
    padded[:, :15] = rgb.reshape(4, 15)
    g3, _, _ = image_to_gray('rgb8', 5, 4, 16, padded.tobytes())  # rows padded to 16 B
    np.testing.assert_array_equal(g3, gray)
    assert image_to_gray('mono8', 5, 4, 5, bytes(20))[2] == 'ok'
    assert 'not supported' in image_to_gray('16UC1', 5, 4, 10, bytes(40))[2]
    assert 'need 60 B' in image_to_gray('rgb8', 5, 4, 15, bytes(59))[2]
    assert 'step 10 B is less' in image_to_gray('rgb8', 5, 4, 10, bytes(60))[2]
    assert 'empty' in image_to_gray('rgb8', 0, 4, 0, b'')[2]


def test_sgbm_recovers_the_depth_of_a_textured_plane():
    rng = np.random.default_rng(1)
    texture = (rng.uniform(0, 255, (480, 800))).astype(np.uint8)
    d = 20  # px: a plane at fx * B / d = 8 m
    left = np.ascontiguousarray(texture[:, 100:740])
    right = np.ascontiguousarray(texture[:, 100 + d:740 + d])
    cam = StereoCamera(640, 480, FX, FX, CX, CY, B, CX)
    pts, pix = StereoMatcher(MatcherConfig()).points(left, right, cam)
    assert len(pts) > 0.5 * 640 * 480
    assert np.median(pts[:, 2]) == pytest.approx(FX * B / d, rel=0.01)
    # Pixel (u, v) reprojects through (u - cx) z / fx, (v - cy) z / fy.
    i = len(pts) // 2
    v, u = pix[i]
    assert pts[i, 0] == pytest.approx((u - CX) * pts[i, 2] / FX)
    assert pts[i, 1] == pytest.approx((v - CY) * pts[i, 2] / FX)


def test_a_textureless_pair_gives_no_points():
    flat = np.full((480, 640), 90, np.uint8)
    cam = StereoCamera(640, 480, FX, FX, CX, CY, B, CX)
    pts, _ = StereoMatcher().points(flat, flat, cam)
    assert len(pts) == 0


# --- the whole stereo path on renders of the simulated scene -----------------------------------
IN_VIEW = [(7.0, 3.0, 0.3), (5.5, 4.0, -0.3)]  # left of the boom, which hides the right


@pytest.fixture(scope='module')
def renders(scene):
    rig = StereoRig(scene.model, 640, 480)
    out = []
    try:
        scene.data.qpos[scene.qadr] = [0.0, -0.6, 1.5, 2.2]
        for truck in IN_VIEW + [(-14.0, 0.0, math.pi / 2)]:
            scene.set_truck_pose(*truck)
            out.append((truck, *rig.render(scene.data)))
    finally:
        rig.close()
    return out


def _cloud(machine, left, right):
    machine.set_joints([0.0, -0.6, 1.5, 2.2])
    cam = StereoCamera(640, 480, FX, FX, CX, CY, B, CX)
    gl, rgb, _ = image_to_gray('rgb8', 640, 480, 1920, left.tobytes())
    gr, _, _ = image_to_gray('rgb8', 640, 480, 1920, right.tobytes())
    lp, rp = machine.optical_pose('stereo_left'), machine.optical_pose('stereo_right')
    cloud, colours, view = stereo_cloud(StereoMatcher(), cam, gl, gr, rgb, lp, rp, machine)
    assert np.nanmin(view.depth) > 1.0 and view.depth.shape == (480, 640)
    return cloud[~machine.self_mask(cloud)], colours, lp[0], view


@pytest.mark.parametrize('index', range(len(IN_VIEW)))
def test_the_stereo_fit_finds_a_truck_in_view(renders, machine, stereo_fitter, error, index):
    truck, left, right = renders[index]
    cloud, colours, eye, view = _cloud(machine, left, right)
    assert len(cloud) > 1000
    assert colours.max() > 100  # colour comes along
    est, why = stereo_fitter.fit(cloud, [(eye, eye[2])], [view])
    assert est is not None, why
    e, eyaw = error(est, truck)
    assert e < 0.10 and eyaw < math.radians(1.0), (est, truck)
    assert abs(est.z) < 0.05
    assert est.std[0] < 0.1
    assert est.violations < 0.03 * est.expected
    # The same points with the truck turned round: the camera sees through where its cab
    # would be, so the free-space check refuses that pose.
    flipped = pose_matrix(est.x, est.y, est.yaw + math.pi)
    ev = stereo_fitter.evaluate(cloud, flipped, [(eye, eye[2])], [view])
    assert ev['violations'] > 0.1 * ev['expected']


def test_no_truck_in_the_cameras_view_gives_no_stereo_estimate(renders, machine,
                                                               stereo_fitter):
    _, left, right = renders[-1]
    cloud, _, eye, view = _cloud(machine, left, right)
    est, why = stereo_fitter.fit(cloud, [(eye, eye[2])], [view])
    assert est is None, est


def test_the_view_check_knows_where_the_cameras_look(machine, truck_model):
    cam = StereoCamera(640, 480, FX, FX, CX, CY, B, CX)
    fp, top = truck_model.footprint, truck_model.top
    machine.set_joints([0.0, -0.6, 1.5, 2.2])
    pos, rot = machine.optical_pose('stereo_left')
    assert footprint_in_view(7.0, 3.0, 0.3, fp, top, cam, pos, rot)
    assert footprint_in_view(1.0, 6.0, 0.0, fp, top, cam, pos, rot)          # its cab's corner
    assert not footprint_in_view(-1.5, 6.0, 0.0, fp, top, cam, pos, rot)     # beside
    assert not footprint_in_view(-8.0, 0.0, 1.57, fp, top, cam, pos, rot)    # behind
    machine.set_joints([math.pi / 2, -0.6, 1.5, 2.2])                        # swung to it
    pos, rot = machine.optical_pose('stereo_left')
    assert footprint_in_view(1.0, 6.0, 0.0, fp, top, cam, pos, rot)
