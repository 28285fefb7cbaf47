"""The truck model from scene.xml and the laser fit on the simulator's own scans."""
import math

from excavator_perception.truck import clusters, crop_mask, Estimate, fuse, pose_matrix
import numpy as np
import pytest


def test_the_model_is_read_from_the_scene(truck_model):
    m = truck_model
    np.testing.assert_allclose(m.footprint, [[-3.0, 4.2], [-1.2, 1.2]], atol=1e-9)
    np.testing.assert_allclose(m.bed_inside, [[-2.6, 2.6], [-1.15, 1.15]], atol=1e-9)
    assert m.wall_top == pytest.approx(2.5)
    assert m.floor_top == pytest.approx(1.45)
    assert m.top == pytest.approx(2.8)


def test_the_outline_at_a_scan_height_is_the_outer_faces(truck_model):
    pts, nrm = truck_model.ring(2.4, 0.01)
    assert np.all(pts[:, 2] == 2.4)
    assert np.allclose(np.linalg.norm(nrm, axis=1), 1.0)
    assert np.abs(pts[:, 1]).max() == pytest.approx(1.2, abs=1e-9)
    assert pts[:, 0].max() == pytest.approx(4.05, abs=1e-9)  # the cab's front
    assert len(truck_model.ring(3.0)[0]) == 0                 # above the cab
    # From y = -5 m the outline's visible part is the near side (and the cab's rear face
    # through the gap between bed and cab), never the far side.
    vis = truck_model.visible(pts, nrm, np.array([0.0, -5.0, 2.4]))
    assert vis.sum() > 500
    assert pts[vis, 1].max() < 0.0


def test_ray_casts_hit_the_near_face(truck_model):
    dirs = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])
    t = truck_model.cast(np.array([[0.0, -5.0, 2.4]]), dirs)
    assert t[0] == pytest.approx(3.8, abs=1e-4)
    assert math.isinf(t[1])


@pytest.mark.parametrize('truck', [(1.0, 6.0, 0.0), (-1.5, -5.0, 0.4), (2.0, 7.5, -0.5),
                                   (0.5, -4.2, 0.1), (3.0, 6.5, math.pi)])
def test_the_laser_fit_finds_the_truck_within_2_cm(lasers, laser_fitter, error, truck):
    beams, eyes, points = lasers.scan(truck)
    est, why = laser_fitter.fit(points, eyes, beams)
    assert est is not None, why
    e, eyaw = error(est, truck)
    assert e < 0.02 and eyaw < math.radians(0.3), (est, truck)
    assert est.std[0] < 0.03 and est.std[1] < 0.03
    assert est.violations <= 0.02 * est.expected


def test_a_prior_makes_the_fit_track_and_a_far_prior_is_ignored(lasers, laser_fitter, error):
    truck = (1.0, 6.0, 0.1)
    beams, eyes, points = lasers.scan(truck)
    first, _ = laser_fitter.fit(points, eyes, beams)
    again, _ = laser_fitter.fit(points, eyes, beams, prior=first)
    assert again.used_prior and again.hypotheses == 1
    assert error(again, truck)[0] < 0.02
    far = Estimate(-6.0, -6.0, 1.0, 0.0, np.eye(3) * 1e-4, 1e-4)
    est, _ = laser_fitter.fit(points, eyes, beams, prior=far)
    assert not est.used_prior and error(est, truck)[0] < 0.02


def test_no_truck_in_view_gives_no_estimate(lasers, laser_fitter):
    beams, eyes, points = lasers.scan((-14.0, 0.0, math.pi / 2))  # behind: the lasers' blind
    est, why = laser_fitter.fit(points, eyes, beams)
    assert est is None
    assert 'no truck seen' in why or 'no cluster' in why


def test_clutter_that_is_not_a_truck_gives_no_estimate(lasers, laser_fitter):
    beams, eyes, _ = lasers.scan((-14.0, 0.0, math.pi / 2))
    rng = np.random.default_rng(3)
    # A round pile of points 3 m across at the scan heights: truck-sized, not truck-shaped.
    a = rng.uniform(0, 2 * math.pi, 400)
    r = 1.5 * np.sqrt(rng.uniform(0, 1, 400))
    clutter = np.column_stack([5.0 + r * np.cos(a), 5.0 + r * np.sin(a),
                               np.where(rng.uniform(size=400) < 0.5, 1.9, 2.4)])
    est, why = laser_fitter.fit(clutter, eyes, None)
    assert est is None, est
    assert 'rejected' in why


def test_a_partly_hidden_truck_is_found_with_a_larger_covariance(lasers, laser_fitter, error):
    truck = (1.0, 6.0, 0.0)
    beams, eyes, points = lasers.scan(truck)
    full, _ = laser_fitter.fit(points, eyes, beams)
    # Hide 3 m of the middle of the near side (as the arm would, hanging in front of it).
    beams, eyes, points = lasers.scan(truck, drop=lambda p: (p[:, 0] > -0.5) & (p[:, 0] < 2.5))
    part, why = laser_fitter.fit(points, eyes, beams)
    assert part is not None, why
    assert error(part, truck)[0] < 0.03
    assert part.inliers < 0.8 * full.inliers
    assert part.cov[1, 1] > 1.3 * full.cov[1, 1]  # across the side wall, of which less is seen
    assert np.linalg.det(part.cov) > 1.2 * np.linalg.det(full.cov)


def test_too_little_of_the_truck_gives_no_estimate(lasers, laser_fitter):
    # Only the tailgate half of the side and the tailgate: a truck crosswise fits the upper
    # lasers' points as well (ambiguous), or the beams of the low laser, which sees under the
    # bed, pass through where the fitted truck would stand.
    beams, eyes, points = lasers.scan((1.0, 6.0, 0.0), drop=lambda p: p[:, 0] > 1.0)
    est, why = laser_fitter.fit(points, eyes, beams)
    assert est is None, est
    assert 'ambiguous' in why or 'pass through where the truck would stand' in why, why


def test_the_fit_drops_the_arm(lasers, laser_fitter, error):
    # The bucket and the stick hang right beside the truck's near wall: their echoes must not
    # pull the fit (they are removed by the machine model's self filter).
    truck = (5.5, 3.2, 0.0)
    beams, eyes, points = lasers.scan(truck, joints=[0.5, -0.6, 1.5, 2.2])
    est, why = laser_fitter.fit(points, eyes, beams)
    assert est is not None, why
    assert error(est, truck)[0] < 0.03


def _est(x, y, yaw, std, source):
    return Estimate(x, y, yaw, 0.0, np.diag([std ** 2, std ** 2, (std / 5) ** 2]), 0.01,
                    source=source)


def test_fusion_weights_by_information_and_refuses_disagreement():
    a, b = _est(1.0, 6.0, 0.0, 0.01, 'lasers'), _est(1.1, 6.0, 0.01, 0.03, 'stereo')
    f, how = fuse(a, b)
    assert how == 'fused' and f.source == 'fused'
    assert f.x == pytest.approx(1.0 + 0.1 * 0.01 ** 2 / (0.01 ** 2 + 0.03 ** 2))
    assert f.cov[0, 0] < a.cov[0, 0]
    far = _est(3.0, 6.0, 0.0, 0.03, 'stereo')
    f, how = fuse(a, far)
    assert f is a and 'disagree' in how
    assert fuse(None, b)[0] is b and fuse(a, None)[0] is a


def test_pose_matrix_is_the_truck_frame():
    T = pose_matrix(1.0, 2.0, math.pi / 2)
    np.testing.assert_allclose(T @ [1.0, 0.0, 0.0, 1.0], [1.0, 3.0, 0.0, 1.0], atol=1e-12)


@pytest.mark.parametrize('truck, cylinders', [
    # From the obstacle evaluation (seed 2026, loads 16 and 21): a pole 0.6 m beside the
    # truck's side joins its cluster; two low objects beside it, one hiding a part of it.
    ((0.287, -5.202, -0.1625), [(3.114, -3.389, 0.488, 2.12)]),
    ((1.710, -6.304, -0.2050), [(2.225, -3.695, 0.686, 1.77), (4.018, -2.666, 0.748, 1.88)])])
def test_poles_and_objects_beside_the_truck_do_not_spoil_its_fit(
        scene, lasers, laser_fitter, error, truck, cylinders):
    scene.set_truck_pose(*truck)
    cols = [list(c) for c in zip(*cylinders)]
    scene.set_obstacles(*cols, [0.0] * len(cylinders), [0.0] * len(cylinders))
    try:
        beams, eyes, points = lasers.scan(truck)
        pts = points[crop_mask(points, laser_fitter.cfg)]
        # The round clusters are the cylinders, and only they.
        cfg = laser_fitter.cfg
        found = clusters(pts, cfg.cluster_eps, cfg.cluster_min_points)
        round_ones = [c for c in found if laser_fitter.round(pts[c, :2])]
        assert len(round_ones) == len(cylinders)
        for c in round_ones:
            centre = pts[c, :2].mean(axis=0)
            assert min(math.hypot(*(centre - cyl[:2])) for cyl in np.array(cylinders)) < 0.8
        est, why = laser_fitter.fit(points, eyes, beams)
        assert est is not None, why
        assert error(est, truck)[0] < 0.03 and error(est, truck)[1] < math.radians(0.5)
    finally:
        scene.set_obstacles([], [], [], [], [], [])


@pytest.mark.parametrize('truck', [(1.0, 6.0, 0.0), (5.5, 3.2, 0.0), (2.0, -5.7, -0.13),
                                   (-1.5, 6.5, 0.4)])
def test_no_piece_of_the_truck_is_round(lasers, laser_fitter, truck):
    # Also when the arm hides a part of it: the pieces are flat faces and corners.
    for joints in (None, [0.5, -0.6, 1.5, 2.2]):
        _, _, points = lasers.scan(truck, joints=joints)
        pts = points[crop_mask(points, laser_fitter.cfg)]
        cfg = laser_fitter.cfg
        for c in clusters(pts, cfg.cluster_eps, cfg.cluster_min_points):
            assert not laser_fitter.round(pts[c, :2]), pts[c, :2].mean(axis=0)
