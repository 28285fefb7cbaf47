"""Obstacles from laser points (excavator_perception.obstacles): selection, cylinders, tracks,
heights from stereo, refusals. Synthetic scans are cast analytically (obstacles.cast_scan:
cylinders, the truck's mesh from TruckModel) from the two lasers' mounts in the model, with
1 cm range noise. Then the recorded scans of bags/obstacle_scans (the real simulator's lasers
among three poles and a walking person; bags/README.md), against the simulator's truth.
Times are sim time; nothing here reads a clock.
"""
import math
from pathlib import Path

from excavator_bags.bagio import open_bag
from excavator_perception.laser import Beams, scan_beams
from excavator_perception.machine import JointHistory, joints_from_state
from excavator_perception.obstacles import CameraView, cast_scan, detect, ObstacleConfig
from excavator_perception.obstacles import ObstacleTracker, passes_over, project, StereoCloud
from excavator_perception.obstacles import top_in_view
from excavator_perception.truck import laser_config, TruckFitter
from excavator_perception.truck_model import TruckModel
import numpy as np
import pytest

BAG = Path(__file__).resolve().parents[4] / 'bags' / 'obstacle_scans'

Q0 = [0.0, -0.6, 1.5, 2.2]   # the machine's start joints: turret along x, arm forward
DT = 0.05                    # [s] the estimator's laser cycle (20 Hz)
TRUCK = (1.0, 6.0, 0.0)      # the simulator's default truck, beside the machine (left)
# Bounds on one cycle's fit of a pole 0.15 to 0.5 m in radius, 3 to 12 m away, 1 cm noise.
CENTRE_TOL = 0.04            # [m]
RADIUS_TOL = 0.03            # [m]


@pytest.fixture(scope='module')
def eyes(machine):
    machine.set_joints(Q0)
    return np.array([machine.site_pose(f'laser_{n}')[0] for n in ('upper', 'lower')])


def scan(eyes, cylinders, truck=None, model=None, seed=0):
    """Both lasers' echoes (the lasers see 270 deg, the machine's back is blind)."""
    rng = np.random.default_rng(seed)
    return np.concatenate([cast_scan(e, cylinders, truck, model, angle_min=-0.75 * math.pi,
                                     angle_max=0.75 * math.pi, rng=rng) for e in eyes])


def nearest(dets, x, y):
    return min(dets, key=lambda d: math.hypot(d.x - x, d.y - y))


def test_the_truck_and_the_ground_are_not_obstacles(truck_model, eyes):
    cfg = ObstacleConfig()
    rng = np.random.default_rng(3)
    ground = np.column_stack([rng.uniform(-10, 10, (200, 2)), rng.uniform(0.0, 0.3, 200)])
    for truck in (TRUCK, (-0.5, -5.5, 0.3), (8.0, 2.0, 1.2)):
        pts = np.concatenate([scan(eyes, [], truck, truck_model), ground])
        assert len(pts) > 500
        assert detect(pts, eyes, truck, truck_model.footprint, cfg) == []
        # Unknown to the extraction, the truck is an obstacle, cut into pieces of max_radius.
        found = detect(pts, eyes, None, truck_model.footprint, cfg)
        assert len(found) >= 3
        assert all(d.radius <= cfg.max_radius * 1.5 for d in found)
        assert all(not d.circle_fit or d.radius <= cfg.max_radius for d in found)


POLES = [(3.0, -1.0, 0.15), (4.0, 3.5, 0.5), (6.0, -4.0, 0.3), (8.0, 1.0, 0.2),
         (9.0, -7.5, 0.4), (11.5, 3.0, 0.15), (5.0, -9.0, 0.25), (-2.0, -6.0, 0.35)]


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_each_pole_is_found_with_its_centre_and_radius(truck_model, eyes, seed):
    cfg = ObstacleConfig()
    cyl = [(x, y, r, 4.0) for x, y, r in POLES]
    pts = scan(eyes, cyl, TRUCK, truck_model, seed=seed)
    dets = detect(pts, eyes, TRUCK, truck_model.footprint, cfg)
    assert len(dets) == len(POLES)
    for x, y, r in POLES:
        d = nearest(dets, x, y)
        assert math.hypot(d.x - x, d.y - y) <= CENTRE_TOL, (x, y, r, d)
        assert abs(d.radius - r) <= RADIUS_TOL, (x, y, r, d)
        assert d.circle_fit


def test_the_width_fallback_puts_the_centre_behind_the_arc(eyes):
    # Three points of a 0.2 m pole at 15 m: the circle fit is not trusted (too few, noisy);
    # the centre still lies behind the visible side, and the radius covers it.
    cfg = ObstacleConfig(fit_rmse=1e-6)  # never trust the fit here
    pts = scan(eyes, [(15.0, -2.0, 0.2, 4.0)])
    (d,) = detect(pts, eyes, None, np.array([[-1, 1], [-1, 1]]), cfg)
    assert not d.circle_fit
    assert math.hypot(d.x - 15.0, d.y + 2.0) <= 0.08
    assert abs(d.radius - 0.2) <= 0.06
    near = np.min(np.hypot(pts[:, 0] - d.x, pts[:, 1] - d.y))
    assert near >= 0.1  # the centre is not on the visible surface


def test_two_close_poles_stay_two_and_touching_ones_are_one(truck_model, eyes):
    cfg = ObstacleConfig()
    fp = truck_model.footprint
    # 0.2 m poles with 0.4 m between their surfaces (more than the 0.3 m cluster gap).
    two = [(6.0, -2.0, 0.2, 4.0), (6.0, -2.8, 0.2, 4.0)]
    dets = detect(scan(eyes, two), eyes, None, fp, cfg)
    assert len(dets) == 2
    for x, y, r, _ in two:
        d = nearest(dets, x, y)
        assert math.hypot(d.x - x, d.y - y) <= CENTRE_TOL and abs(d.radius - r) <= RADIUS_TOL
    # 0.1 m apart: one obstacle that covers both.
    one = [(6.0, -2.0, 0.2, 4.0), (6.0, -2.5, 0.2, 4.0)]
    (d,) = detect(scan(eyes, one), eyes, None, fp, cfg)
    for x, y, r, _ in one:
        assert math.hypot(d.x - x, d.y - y) + r <= d.radius + 0.05


def test_a_wall_becomes_a_row_of_cylinders_that_covers_it(eyes):
    cfg = ObstacleConfig()
    # A wall 6 m long, as a dense row of thin poles.
    wall = [(7.0, y, 0.05, 4.0) for y in np.arange(-6.0, 0.0, 0.08)]
    pts = scan(eyes, wall)
    dets = detect(pts, eyes, None, np.array([[-1, 1], [-1, 1]]), cfg)
    assert 3 <= len(dets) <= 5
    centres = np.array([[d.x, d.y] for d in dets])
    radii = np.array([d.radius for d in dets])
    dist = np.hypot(pts[:, None, 0] - centres[None, :, 0], pts[:, None, 1] - centres[None, :, 1])
    assert np.all((dist <= radii[None, :] + 3 * cfg.range_noise).any(axis=1))
    assert radii.max() <= cfg.max_radius * 1.5


def run(tracker, eyes, frames, truck=None, model=None, t0=10.0):
    """Feed (cylinders per cycle) to the tracker every DT; the reported obstacles per cycle."""
    out = []
    for k, cyl in enumerate(frames):
        out.append(tracker.update(t0 + k * DT, scan(eyes, cyl, truck, model, seed=k), eyes,
                                  truck))
    return out


def test_poles_tracked_still_with_their_sizes(truck_model, eyes):
    tracker = ObstacleTracker(truck=truck_model)
    cyl = [(x, y, r, 4.0) for x, y, r in POLES]
    out = run(tracker, eyes, [cyl] * 20, TRUCK, truck_model)
    final = out[-1]
    assert len(final) == len(POLES)
    assert len({o.id for o in final}) == len(POLES)
    margin = tracker.cfg.radius_margin
    for x, y, r in POLES:
        o = min(final, key=lambda o: math.hypot(o.x - x, o.y - y))
        assert math.hypot(o.x - x, o.y - y) <= 0.02, o
        assert abs(o.radius - margin - r) <= 0.02, o
        assert math.hypot(o.vx, o.vy) <= 0.1, o
        assert not o.height_measured and o.height == tracker.cfg.assumed_height


@pytest.mark.parametrize('start, heading', [((3.0, -8.0), 90.0), ((10.0, 2.0), -150.0),
                                            ((4.0, -3.0), 0.0)])
def test_a_walking_person_gets_its_velocity_and_keeps_its_id(truck_model, eyes, start,
                                                             heading):
    speed, radius = 1.4, 0.25
    v = speed * np.array([math.cos(math.radians(heading)), math.sin(math.radians(heading))])
    pole = (6.0, 2.5, 0.3, 4.0)  # a pole nearby, which the person must not be confused with
    frames = [[(start[0] + v[0] * k * DT, start[1] + v[1] * k * DT, radius, 1.9), pole]
              for k in range(41)]
    tracker = ObstacleTracker(truck=truck_model)
    out = run(tracker, eyes, frames, TRUCK, truck_model)
    assert not out[0] and not out[1]  # min_hits: 3 cycles
    ids = set()
    for k, obs in enumerate(out[2:], start=2):
        px, py = start[0] + v[0] * k * DT, start[1] + v[1] * k * DT
        person = [o for o in obs if math.hypot(o.x - px, o.y - py) < 0.3]
        assert len(person) == 1, (k, obs)
        ids.add(person[0].id)
        if k * DT >= 0.5:  # 0.5 s after it was first seen
            err = math.hypot(person[0].vx - v[0], person[0].vy - v[1])
            assert err <= 0.3, (k, person[0])
            assert math.hypot(person[0].x - px, person[0].y - py) <= 0.06
    assert len(ids) == 1
    still = [o for o in out[-1] if math.hypot(o.x - pole[0], o.y - pole[1]) < 0.3]
    assert len(still) == 1 and math.hypot(still[0].vx, still[0].vy) <= 0.1


def test_a_still_object_that_is_partly_hidden_is_published_still(eyes):
    """Two touching objects (one cluster, not a circle: the width's fit) whose left part the arm
    hides every other pair of cycles: the fitted centre jumps by half a metre, which the filter
    takes for metres per second. It is never moving_distance from where it was first seen for
    min_hits cycles in a row, so its published velocity is 0 (seen in the simulator: 0.4 m/s,
    and the protective field took the object for a person)."""
    things = [(6.47, -2.08, 0.58, 4.0), (6.21, -2.23, 0.74, 4.0)]

    def speeds(cfg):
        tracker = ObstacleTracker(cfg, footprint=np.array([[-1, 1], [-1, 1]]))
        out = []
        for k in range(40):
            pts = scan(eyes, things, seed=k)
            if (k // 2) % 2:
                pts = pts[pts[:, 1] < -2.0]   # the part the arm hides is gone
            obs = tracker.update(10.0 + k * DT, pts, eyes, None)
            assert len(obs) == (1 if k >= 2 else 0), (k, obs)
            out += [math.hypot(o.vx, o.vy) for o in obs]
        assert tracker._next_id == 2   # one track all along
        return out
    assert max(speeds(ObstacleConfig())) == 0.0
    assert max(speeds(ObstacleConfig(moving_distance=0.0))) > 1.0   # the filter's own


def test_min_hits_and_timeout(truck_model, eyes):
    cfg = ObstacleConfig(min_hits=4, timeout=0.5)
    tracker = ObstacleTracker(cfg, truck=truck_model)
    pole = [(6.0, -3.0, 0.3, 4.0)]
    out = run(tracker, eyes, [pole] * 6 + [[]] * 15)
    assert [len(o) for o in out[:6]] == [0, 0, 0, 1, 1, 1]
    first = out[3][0].id
    # Unseen from cycle 6 (t0 + 0.30 s): still reported (predicted) up to 0.5 s after its last
    # sighting at cycle 5, dropped after.
    for k in range(6, 21):
        gone = (k - 5) * DT > cfg.timeout + 1e-9
        assert len(out[k]) == (0 if gone else 1), k
    # Seen again: a new track, a new id, and min_hits again.
    again = run(tracker, eyes, [pole] * 4, t0=12.0)
    assert [len(o) for o in again] == [0, 0, 0, 1]
    assert again[-1][0].id != first


def test_time_going_back_forgets_the_tracks(eyes):
    tracker = ObstacleTracker(footprint=np.array([[-1, 1], [-1, 1]]))
    pole = [(6.0, -3.0, 0.3, 4.0)]
    assert len(run(tracker, eyes, [pole] * 3, t0=20.0)[-1]) == 1
    assert run(tracker, eyes, [pole], t0=5.0) == [[]]  # a reset: min_hits again
    assert len(tracker.tracks) == 1


# --- heights from stereo ----------------------------------------------------------------------
def cameras(machine):
    """Both cameras at the start joints: 640 x 480, fx = fy = 320 (as simulated), nothing
    hidden."""
    machine.set_joints(Q0)
    out = []
    for side in ('left', 'right'):
        pos, rot = machine.optical_pose(f'stereo_{side}')
        out.append(CameraView(320.0, 320.0, 320.0, 240.0, 640, 480, pos, rot))
    return out


def pole_cloud(cams, x, y, r, height, step=0.05):
    """Stereo points on a pole's side facing the cameras, only where both images see them."""
    a = math.atan2(cams[0].pos[1] - y, cams[0].pos[0] - x) + np.linspace(-1.2, 1.2, 13)
    z = np.linspace(0.0, height, int(round(height / step)) + 1)
    aa, zz = np.meshgrid(a, z)
    pts = np.column_stack([x + r * np.cos(aa.ravel()), y + r * np.sin(aa.ravel()), zz.ravel()])
    seen = np.ones(len(pts), dtype=bool)
    for cam in cams:
        u, v, d = project(cam, pts)
        seen &= (d > 0) & (u >= 0) & (u < cam.width) & (v >= 0) & (v < cam.height)
    return pts[seen]


def test_height_from_stereo_where_its_top_was_seen_else_assumed(machine, eyes):
    cams = cameras(machine)
    cfg = ObstacleConfig()
    short = (8.0, 1.5, 0.3, 3.0)   # in view, top at 3 m: seen
    tall = (3.5, 2.2, 0.2, 10.0)   # in view, but its top is above the images' top edge
    aside = (2.0, -6.0, 0.3, 3.0)  # outside the cameras' view: no stereo points
    cloud = np.concatenate([pole_cloud(cams, *short), pole_cloud(cams, *tall)])
    assert len(pole_cloud(cams, *aside)) == 0
    assert len(pole_cloud(cams, *tall)) > 100  # seen, up to the images' top edge (~4.5 m)
    tracker = ObstacleTracker(cfg, footprint=np.array([[-1, 1], [-1, 1]]))
    cyl = [short, tall, aside]
    for k in range(4):
        stereo = StereoCloud(10.0, cloud, cams) if k >= 2 else None
        obs = tracker.update(10.0 + k * DT, scan(eyes, cyl, seed=k), eyes, None, stereo)
    by = {c: min(obs, key=lambda o: math.hypot(o.x - c[0], o.y - c[1])) for c in cyl}
    assert by[short].height_measured
    # Its top (its highest point) plus height_margin: never below the truth.
    assert 3.0 - 0.02 <= by[short].height <= 3.0 + cfg.height_margin + 0.02
    assert not by[tall].height_measured and by[tall].height == cfg.assumed_height
    assert not by[aside].height_measured and by[aside].height == cfg.assumed_height
    assert len(tracker.unmeasured()) == 2
    # A stereo cloud older than stereo_max_age gives no height.
    fresh = ObstacleTracker(cfg, footprint=np.array([[-1, 1], [-1, 1]]))
    for k in range(4):
        stereo = StereoCloud(10.0 - cfg.stereo_max_age - 0.01, cloud, cams)
        obs = fresh.update(10.0 + k * DT, scan(eyes, [short], seed=k), eyes, None, stereo)
    assert not obs[0].height_measured


def test_a_top_that_either_camera_could_not_see_is_not_measured(machine, eyes):
    cams = cameras(machine)
    pole = (8.0, 1.5, 0.3, 3.0)
    above = np.array([8.0, 1.5, 3.3])
    assert top_in_view(cams, above)
    # The machine hid it from the right camera (the arm's outline is masked out there): the
    # cloud, made of what both saw, stops where the mask begins. Seen in the simulator.
    u, v, _ = project(cams[1], above)
    hidden = np.zeros((480, 640), dtype=bool)
    hidden[:int(v[0]) + 20, int(u[0]) - 30:int(u[0]) + 30] = True
    masked = [cams[0], CameraView(**{**cams[1].__dict__, 'hidden': hidden})]
    assert not top_in_view(masked, above)
    cut = pole_cloud(cams, *pole)
    tracker = ObstacleTracker(footprint=np.array([[-1, 1], [-1, 1]]))
    for k in range(4):
        obs = tracker.update(10.0 + k * DT, scan(eyes, [pole], seed=k), eyes, None,
                             StereoCloud(10.0, cut, masked))
    assert not obs[0].height_measured
    # Something in front of the place above the top, in the cloud.
    u, v, z = project(cams[0], above)
    ray = (above - cams[0].pos) / np.linalg.norm(above - cams[0].pos)
    assert not top_in_view(cams, above, (cams[0].pos + ray * (z[0] - 1.0))[None, :])
    assert top_in_view(cams, above, (cams[0].pos + ray * (z[0] + 2.0))[None, :])  # behind it
    assert not top_in_view(cams, np.array([-5.0, 0.0, 2.0]))  # behind the cameras
    assert not top_in_view(cams, np.array([4.0, 0.0, 8.0]))   # above the images
    assert not top_in_view([], above)


def test_what_hangs_above_a_gap_is_not_the_top(machine, eyes):
    """The bucket passing over a 1.9 m object, in the stereo cloud over its footprint: the
    column of points counts from the ground up to the first gap of more than column_gap; the
    bucket's points above the gap are not the object's top (seen in the simulator: a 1.96 m
    object measured 5.5 m high, which tripped the protective field under the bucket)."""
    cams = cameras(machine)
    cfg = ObstacleConfig()
    low = (8.0, 1.5, 0.3, 1.9)
    column = pole_cloud(cams, *low)
    rng = np.random.default_rng(1)
    bucket = np.column_stack([low[0] + rng.uniform(-0.6, 0.6, 300),
                              low[1] + rng.uniform(-0.6, 0.6, 300),
                              rng.uniform(3.0, 3.6, 300)])
    assert top_in_view(cams, np.array([low[0], low[1], 3.6 + cfg.top_view_margin]))
    for cloud, want in ((column, 1.9), (np.concatenate([column, bucket]), 1.9)):
        tracker = ObstacleTracker(cfg, footprint=np.array([[-1, 1], [-1, 1]]))
        for k in range(4):
            obs = tracker.update(10.0 + k * DT, scan(eyes, [low], seed=k), eyes, None,
                                 StereoCloud(10.0 + k * DT, cloud, cams))
        assert obs[0].height_measured
        assert want - 0.05 <= obs[0].height <= want + cfg.height_margin + 0.02, obs[0]
    # Without the gap rule the bucket is taken for the top.
    tracker = ObstacleTracker(ObstacleConfig(column_gap=10.0),
                              footprint=np.array([[-1, 1], [-1, 1]]))
    for k in range(4):
        obs = tracker.update(10.0 + k * DT, scan(eyes, [low], seed=k), eyes, None,
                             StereoCloud(10.0 + k * DT, np.concatenate([column, bucket]), cams))
    assert obs[0].height > 3.5


# --- refusals ---------------------------------------------------------------------------------
def test_bad_input_is_refused_with_a_reason(eyes):
    tracker = ObstacleTracker(footprint=np.array([[-1, 1], [-1, 1]]))
    good = scan(eyes, [(6.0, -3.0, 0.3, 4.0)])
    with pytest.raises(ValueError, match=r'points must be an \(N, 3\) array'):
        tracker.update(1.0, good[:, :2], eyes)
    bad = good.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match='1 non-finite rows'):
        tracker.update(1.0, bad, eyes)
    with pytest.raises(ValueError, match='finite sim time'):
        tracker.update(math.nan, good, eyes)
    with pytest.raises(ValueError, match='at least one laser position'):
        tracker.update(1.0, good, np.zeros((0, 3)))
    with pytest.raises(ValueError, match=r'truck must be None or \(x'):
        tracker.update(1.0, good, eyes, truck=(1.0, 2.0))
    with pytest.raises(ValueError, match='truck pose must be finite'):
        tracker.update(1.0, good, eyes, truck=(1.0, math.inf, 0.0))
    with pytest.raises(ValueError, match='beam_angle must be'):
        tracker.update(1.0, good, eyes, beam_angle=0.0)
    with pytest.raises(ValueError, match='stereo must be a StereoCloud'):
        tracker.update(1.0, good, eyes, stereo=np.zeros((3, 3)))
    with pytest.raises(ValueError, match='footprint must be'):
        ObstacleTracker(footprint=np.array([[1.0, -1.0], [-1.0, 1.0]]))
    # An empty cycle is fine: nothing there.
    assert tracker.update(1.0, np.zeros((0, 3)), eyes) == []


@pytest.mark.parametrize('field, value, why', [
    ('cluster_gap', 0.0, 'be > 0'), ('timeout', -1.0, 'be > 0'),
    ('truck_margin', -0.1, 'be >= 0'), ('min_hits', 0, 'integer >= 1'),
    ('min_points', 2.5, 'integer >= 1'), ('radius_smoothing', 0.0, r'in \(0, 1\]'),
    ('height_percentile', 120.0, r'in \[0, 100\]'), ('assumed_height', math.nan, 'finite'),
    ('gate', 'far', 'finite number')])
def test_bad_config_is_refused_with_a_reason(field, value, why):
    with pytest.raises(ValueError, match=f'ObstacleConfig.{field} must .*{why}'):
        ObstacleConfig(**{field: value})


# --- recorded scans ---------------------------------------------------------------------------
def _stamp(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def replay(machine, truck_model, bag=BAG, rate=20.0, margin=0.15):
    """The estimator's laser thread on a bag, without ROS: sweeps (both scans of a stamp) at
    most `rate` per second of sim time, into base_link at the joints of their stamp, the
    machine's own points removed (`margin`: self_filter_margin), the truck fitted once by the
    lasers, then ObstacleTracker. Returns (cycles [(t, obstacles)], truck fit, truths [(t,
    Obstacles)], truck truth (x, y, yaw), sweeps [(t, points)])."""
    with open_bag(bag) as b:
        msgs = [(m.topic, b.deserialize(m)) for m in b.messages(
            ['/joint_states', '/scan/upper', '/scan/lower', '/sim/obstacles', '/sim/truck_pose'])]
    joints = JointHistory(horizon=1e9)
    sweeps, truths, truck_truth = {}, [], None
    for topic, m in msgs:
        if topic == '/joint_states':
            joints.add(_stamp(m.header.stamp), joints_from_state(list(m.name), list(m.position)))
        elif topic.startswith('/scan/'):
            sweeps.setdefault(round(_stamp(m.header.stamp), 6), {})[topic] = m
        elif topic == '/sim/obstacles':
            truths.append((_stamp(m.header.stamp), m))
        else:
            q = m.pose.orientation
            truck_truth = (m.pose.position.x, m.pose.position.y, 2.0 * math.atan2(q.z, q.w))
    # A model of its own: TruckModel caches its outlines by height rounded to 0.1 mm, and the
    # bag's scan heights (FK, 2.4 m + 1e-16) would leave theirs in the session's fixture.
    fitter = TruckFitter(TruckModel(), laser_config(), 'lasers')
    tracker = ObstacleTracker(footprint=truck_model.footprint)
    cycles, seen, truck, last = [], [], None, -math.inf
    for t in sorted(sweeps):
        if len(sweeps[t]) < 2 or t - last < 1.0 / rate - 1e-6:
            continue
        last = t
        machine.set_joints(joints.at(t))
        beams = []
        for _, m in sorted(sweeps[t].items()):
            origin, rot = machine.site_pose(m.header.frame_id)
            b = scan_beams(np.asarray(m.ranges, dtype=float), m.angle_min, m.angle_increment,
                           m.range_min, m.range_max, origin, rot, t, m.header.frame_id)
            keep = np.ones(len(b.ranges), dtype=bool)
            keep[np.nonzero(b.echo)[0][machine.self_mask(b.points, margin)]] = False
            beams.append(Beams(t, b.frame_id, b.origin, b.dirs[keep], b.ranges[keep],
                               b.echo[keep]))
        points = np.concatenate([b.points for b in beams])
        if truck is None:
            truck, why = fitter.fit(points, [(b.origin, b.height) for b in beams], beams, None, t)
            assert truck is not None, why
        pose = (truck.x, truck.y, truck.yaw)
        cycles.append((t, tracker.update(t, points, np.array([b.origin for b in beams]), pose,
                                         beam_angle=m.angle_increment)))
        seen.append((t, points))
    return cycles, truck, truths, truck_truth, seen


def truth_at(truths, t):
    """The simulator's cylinders at t: (x, y, radius, vx, vy) each (constant velocities)."""
    tt, m = min(truths, key=lambda item: abs(item[0] - t))
    return [(m.x[i] + m.vx[i] * (t - tt), m.y[i] + m.vy[i] * (t - tt), m.radius[i], m.vx[i],
             m.vy[i]) for i in range(len(m.id))]


def test_recorded_scans_against_the_simulators_truth(machine, truck_model):
    assert BAG.exists(), f'the shipped bag {BAG} is missing (tools/make_obstacle_bag.py makes it)'
    cycles, truck, truths, truck_truth, seen = replay(machine, truck_model)
    margin = ObstacleConfig().radius_margin
    # The truck pose the extraction was given came from the lasers (the truth only checks it).
    assert math.hypot(truck.x - truck_truth[0], truck.y - truck_truth[1]) <= 0.05
    placed = [t for t, m in truths if len(m.id)]
    assert placed and len(truth_at(truths, placed[0])) == 4  # three poles and a person
    t_empty = max(t for t, m in truths if not len(m.id))
    # Before the obstacles: the truck alone, and nothing is reported.
    before = [obs for t, obs in cycles if t <= t_empty]
    assert len(before) >= 5 and all(obs == [] for obs in before)
    ids = {}
    first_seen, first_report = {}, {}
    centre, radius, speed_err = [], [], []
    for (t, obs), (_, points) in zip(cycles, seen):
        if t <= t_empty:
            continue
        truth = truth_at(truths, t)
        # Nothing but the simulator's cylinders is reported (no false obstacles).
        assert all(min(math.hypot(o.x - x, o.y - y) for x, y, *_ in truth) <= 0.3 for o in obs)
        for i, (x, y, r, vx, vy) in enumerate(truth):
            near = np.hypot(points[:, 0] - x, points[:, 1] - y) <= r + 0.05
            if near.sum() >= 3:
                first_seen.setdefault(i, t)
            match = [o for o in obs if math.hypot(o.x - x, o.y - y) <= 0.3]
            assert len(match) <= 1, (t, i, obs)
            if not match:
                continue
            o = match[0]
            first_report.setdefault(i, t)
            assert ids.setdefault(i, o.id) == o.id, f'obstacle {i} changed id at {t:.2f} s'
            centre.append(math.hypot(o.x - x, o.y - y))
            radius.append(abs(o.radius - margin - r))
            if t - first_report[i] >= 0.5:
                speed_err.append(math.hypot(o.vx - vx, o.vy - vy))
        # Once reported, reported in every cycle.
        assert len(obs) == len(first_report), (t, obs)
    assert sorted(first_report) == [0, 1, 2, 3]
    latency = [first_report[i] - first_seen[i] for i in first_report]
    print(f'\nbags/obstacle_scans, {len(cycles)} cycles at 20 Hz: centre error median '
          f'{np.median(centre) * 100:.1f} cm, max {max(centre) * 100:.1f} cm; radius error '
          f'median {np.median(radius) * 100:.1f} cm, max {max(radius) * 100:.1f} cm; velocity '
          f'error (0.5 s after the first report) median {np.median(speed_err):.3f} m/s, max '
          f'{max(speed_err):.3f} m/s; detection latency (first sweep that shows it to its '
          f'first report) {min(latency):.2f} to {max(latency):.2f} s of sim time')
    assert max(centre) <= 0.05
    assert max(radius) <= 0.03
    assert max(speed_err) <= 0.3
    assert max(latency) <= 0.15  # min_hits 3 at 20 Hz: two cycles after the first sighting


def test_a_low_object_under_a_laser_plane_is_bounded_by_it_a_tall_one_is_not():
    """The 1.1 m laser sees both; the planes at 1.9 and 2.4 m pass over the 1.5 m box (its top
    is below 1.9 m) and hit the 4 m pole (its top unknown: assumed tall)."""
    eyes = [(1.45, 1.25, 2.4), (1.45, -1.25, 1.9), (1.45, 0.0, 1.1)]
    things = [(5.0, 3.0, 0.5, 1.5), (5.0, -3.0, 0.3, 4.0)]
    tracker = ObstacleTracker(ObstacleConfig())
    found = []
    for k in range(6):
        scans = [cast_scan(e, things, beams=True, rng=np.random.default_rng(k)) for e in eyes]
        points = np.concatenate([b.points for b in scans])
        found = tracker.update(0.05 * k, points, np.array(eyes), None,
                               scans=[(b.origin, b.dirs, b.ranges) for b in scans])
    by_y = sorted(found, key=lambda o: o.y)
    assert len(by_y) == 2
    pole, box = by_y
    assert not box.height_measured and box.height == pytest.approx(1.9)
    assert not pole.height_measured and pole.height == ObstacleConfig().assumed_height
    # Without the beams, nothing bounds it: assumed tall.
    tracker = ObstacleTracker(ObstacleConfig())
    for k in range(6):
        scans = [cast_scan(e, things, beams=True, rng=np.random.default_rng(k)) for e in eyes]
        found = tracker.update(0.05 * k, np.concatenate([b.points for b in scans]),
                               np.array(eyes), None)
    assert all(o.height == ObstacleConfig().assumed_height for o in found)


def test_passes_over_needs_beams_aimed_at_it_that_went_past():
    origin = np.array([0.0, 0.0, 1.9])
    a = np.radians(np.arange(-10.0, 10.01, 0.25))
    dirs = np.column_stack([np.cos(a), np.sin(a), np.zeros_like(a)])
    far = np.full(len(a), np.inf)
    assert passes_over((origin, dirs, far), 5.0, 0.0, 0.5)
    blocked = far.copy()
    blocked[np.abs(a) < 0.05] = 4.6        # an echo on it
    assert not passes_over((origin, dirs, blocked), 5.0, 0.0, 0.5)
    # Not aimed at it at all: no bound.
    assert not passes_over((origin, dirs, far), -5.0, 0.0, 0.5)


def test_echoes_in_a_dig_zone_are_soil_not_obstacles():
    from excavator_perception.obstacles import obstacle_mask, ObstacleConfig
    pts = np.array([[9.0, -1.0, 1.1], [4.0, 3.0, 1.1], [9.0, -1.0, 0.1]])
    fp = np.array([[-2.65, 4.05], [-1.2, 1.2]])
    keep = obstacle_mask(pts, None, fp, ObstacleConfig())
    assert keep.tolist() == [True, True, False]
    zones = np.array([[9.5, -1.5, 2.0]])
    keep = obstacle_mask(pts, None, fp, ObstacleConfig(), zones)
    assert keep.tolist() == [False, True, False]
