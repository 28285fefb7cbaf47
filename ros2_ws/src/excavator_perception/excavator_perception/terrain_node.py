"""terrain: height maps of the pile and of the load in the truck's bed, from two stereo pairs.

Subscribes, for each pair, PREFIX/{left,right}/image_raw and camera_info: the cab's pair
(stereo/...: looking ahead from the cab roof, it sees the pile's face whenever the turret faces
the pile) and the boom's (boom_stereo/...: looking down from near the boom's tip, it sees the
bed from above while the bucket dumps, and the pile from above while it digs). The planar
lasers' scans (scan_topics; the low one, 1.1 m up, cuts the pile's face along a contour that
the bucket, hanging in front of the face, hides from the cameras) add their echoes. Also
joint_states (each pair's pose at its images' stamp, the machine's own bodies to leave out, and
the bucket's own volume: the cells its box crossed stand at most where it entered them, so the
cut just made is in the map before any sensor sees it again) and truck/pose (the perceived
truck: the bed's frame). Publishes, latched, after every pair it uses:

  perception/pile_map   excavator_interfaces/HeightMap  (base_link; the work area's surface)
  perception/bed_map    excavator_interfaces/HeightMap  (truck; the load above the bed's floor,
                        its volume, mass and centre offset)

The work is terrain.py's: SGBM on the pair (stereo.py, as the truck estimator's), the machine
masked out (its arm in the images, the stick and the bucket for the boom's pair, which rides on
the boom; then every body in 3D), the cloud put into the maps (the bed's without the column
under the bucket, where its load falls while it dumps). A worker thread does it, each pair at
up to `rate` Hz of sim time; the callbacks only hand over.
When sim time jumps back (a reset), both maps are forgotten.
"""
import math
import threading
import time
from typing import Dict, Optional

from excavator_common.params import declare, Param
from excavator_common.qos import LATCHED, reliable, SENSOR
from excavator_common.spin import spin
from excavator_common.timeutil import stamp_s, to_stamp
from excavator_interfaces.msg import HeightMap
from geometry_msgs.msg import PoseWithCovarianceStamped
import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image, JointState, LaserScan

from .laser import scan_beams
from .machine import JointHistory, joints_from_state, MachineModel
from .stereo import camera_from_info, image_to_gray, MatcherConfig, stereo_cloud, StereoMatcher
from .terrain import BedConfig, BedMap, PileMap, StampWatch, TerrainMap, WorkAreaConfig


def under_bucket(machine: MachineModel, pts: np.ndarray, radius: float = 1.3) -> np.ndarray:
    """Points below the bucket, within `radius` [m] of its middle horizontally: where its load
    falls (a dump's stream, what spills from it) or where it cuts; not the surface."""
    d = machine.data
    b = machine.bucket_id
    centre = d.xpos[b] + d.xmat[b].reshape(3, 3) @ np.array([0.8, 0.0, 0.4])
    pos, _ = machine._in_base(centre, np.eye(3))
    near = np.hypot(pts[:, 0] - pos[0], pts[:, 1] - pos[1]) < radius
    return near & (pts[:, 2] < pos[2] + 0.5)


def _map_msg(m: TerrainMap, frame: str, stamp: float, volume: float, mass: float,
             offset: float = 0.0) -> HeightMap:
    msg = HeightMap()
    msg.header.stamp = to_stamp(stamp)
    msg.header.frame_id = frame
    s = m.spec
    msg.origin_x, msg.origin_y, msg.resolution = s.x0, s.y0, s.resolution
    msg.width, msg.height = s.nx, s.ny
    msg.floor = m.floor
    msg.heights = m.heights.astype(np.float32).ravel().tolist()
    msg.seen_share = m.seen_share()
    msg.volume_m3, msg.mass_kg, msg.centre_offset_m = volume, mass, offset
    return msg


class TerrainNode(Node):
    """Wiring: images, camera info, joints and the truck in; the two maps out."""

    def __init__(self):
        super().__init__('terrain')
        p = declare(self, [
            Param('image_prefixes', ['stereo', 'boom_stereo'], 'the pairs: PREFIX/{left,right}/'
                  'image_raw and camera_info; the cameras of the description model are '
                  'PREFIX_left and PREFIX_right', read_only=True),
            Param('rate', 1.0, 'highest rate at which each pair is used, in sim time', 'Hz',
                  0.1, 20.0, read_only=True),
            Param('mask_margin', 0.3, 'points this close to the machine (and its payload) are '
                  'not used', 'm', 0.0, 1.0, read_only=True),
            Param('scan_topics', ['scan/low'], 'planar lasers whose echoes go into the pile map '
                  '(their sites laser_<last part of the name> in the model)', read_only=True),
            Param('scan_rate', 2.0, 'highest rate at which each laser is used, in sim time',
                  'Hz', 0.1, 40.0, read_only=True),
            Param('density', 1600.0, 'bulk density of the loose soil (bed mass = volume x '
                  'this)', 'kg/m^3', 500.0, 3000.0, read_only=True),
            Param('resolution', 0.2, 'cell size of both maps', 'm', 0.05, 1.0, read_only=True),
            Param('max_depth', 16.0, 'stereo points farther from the camera are not used', 'm',
                  2.0, 50.0, read_only=True),
            Param('min_points', 3, 'points a cell needs in one cloud to be updated', '', 1, 100,
                  read_only=True),
            Param('carve_margin', 0.4, 'free space in the pile map: the rays to the points '
                  'lower the cells they passed under, except this near their ends (a stereo '
                  "point's depth error)", 'm', 0.0, 5.0, read_only=True),
            Param('carve_tolerance', 0.1, 'free space: a cell is lowered only where rays passed '
                  'this far below its height, to there', 'm', 0.0, 2.0, read_only=True),
            Param('carve_min_rays', 2, 'free space: rays that must pass under a cell to lower it '
                  '(0: the pile map does not use free space)', '', 0, 100, read_only=True),
            Param('bucket_sweep', True, "free space from the machine's own bucket: the map's "
                  'cells that its box crossed (joint_states and the machine model) stand at '
                  'most where it entered them (false: off)', read_only=True),
            Param('sweep_period', 0.05, 'the bucket is swept through the joint states at this '
                  'period of sim time', 's', 0.01, 0.5, read_only=True),
            Param('truck_frame', 'truck', 'frame of the bed map (the perceived truck)'),
            Param('base_frame', 'base_link', 'frame of the pile map'),
        ])
        self.p = p
        self.bed = BedMap(BedConfig(resolution=p['resolution'], density=p['density']),
                          min_points=p['min_points'])
        self.pile = PileMap(WorkAreaConfig(resolution=p['resolution'],
                                           carve_margin=p['carve_margin'],
                                           carve_tolerance=p['carve_tolerance'],
                                           carve_min_rays=p['carve_min_rays'],
                                           bucket_sweep=p['bucket_sweep']),
                            min_points=p['min_points'])
        self.machine = MachineModel()
        self.matcher = StereoMatcher(MatcherConfig(max_depth=p['max_depth']))
        # Long enough that the bucket's sweep (after each job of the worker) misses no motion.
        self.joints = JointHistory(horizon=6.0, max_extrapolation=0.1)
        self._swept_to = -math.inf   # [s] sim time up to which the bucket has been swept
        self.truck: Optional[tuple] = None
        self.images: Dict[tuple, Image] = {}     # (prefix, side): the newest
        self.infos: Dict[tuple, CameraInfo] = {}
        self._cv = threading.Condition()
        self._stop = False
        self.prefixes = list(p['image_prefixes'])
        self._last = {prefix: -math.inf for prefix in self.prefixes}  # sim time last used
        self._stamps = StampWatch(jump=1.0)  # each pair's newest stamp (a reset goes back)
        self._warned: Dict[str, float] = {}
        self.pairs_used = {prefix: 0 for prefix in self.prefixes}
        for prefix in self.prefixes:
            for side in ('left', 'right'):
                key = (prefix, side)
                self.create_subscription(Image, f'{prefix}/{side}/image_raw',
                                         lambda m, k=key: self._on_image(k, m), SENSOR)
                self.create_subscription(CameraInfo, f'{prefix}/{side}/camera_info',
                                         lambda m, k=key: self._on_info(k, m), SENSOR)
        self.create_subscription(JointState, 'joint_states', self._on_joints, reliable(100))
        self._scans: Dict[str, LaserScan] = {}
        self._scan_last = {t: -math.inf for t in p['scan_topics']}
        for topic in p['scan_topics']:
            self.create_subscription(LaserScan, topic,
                                     lambda m, k=topic: self._on_scan(k, m), SENSOR)
        self.create_subscription(PoseWithCovarianceStamped, 'truck/pose', self._on_truck,
                                 LATCHED)
        self.pile_pub = self.create_publisher(HeightMap, 'perception/pile_map', LATCHED)
        self.bed_pub = self.create_publisher(HeightMap, 'perception/bed_map', LATCHED)
        self._thread = threading.Thread(target=self._loop, name='terrain', daemon=True)

    def start(self) -> None:
        self._thread.start()
        self.get_logger().info(
            f'terrain maps from {", ".join(self.prefixes)}, each at up to {self.p["rate"]:g} Hz '
            f'of sim time: perception/pile_map ({self.p["base_frame"]}), perception/bed_map '
            f'({self.p["truck_frame"]}), {self.p["resolution"]:g} m cells')

    def stop(self) -> None:
        with self._cv:
            self._stop = True
            self._cv.notify()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)

    def _warn(self, key: str, text: str, period: float = 5.0) -> None:
        now = time.monotonic()
        if now - self._warned.get(key, -math.inf) >= period:
            self._warned[key] = now
            self.get_logger().warning(text)

    # --- callbacks: hand over only ----------------------------------------------------------
    def _on_image(self, key: tuple, msg: Image) -> None:
        with self._cv:
            self.images[key] = msg
            self._cv.notify()

    def _on_scan(self, topic: str, msg: LaserScan) -> None:
        with self._cv:
            self._scans[topic] = msg
            self._cv.notify()

    def _on_info(self, key: tuple, msg: CameraInfo) -> None:
        with self._cv:
            self.infos[key] = msg

    def _on_joints(self, msg: JointState) -> None:
        q = joints_from_state(msg.name, msg.position)
        if q is None or not np.all(np.isfinite(q)):
            self._warn('joints', 'joint_states without finite positions of the 4 joints; '
                       'ignored')
            return
        with self._cv:
            self.joints.add(stamp_s(msg.header.stamp), q)

    def _on_truck(self, msg: PoseWithCovarianceStamped) -> None:
        o, pos = msg.pose.pose.orientation, msg.pose.pose.position
        yaw = math.atan2(2.0 * (o.w * o.z + o.x * o.y), 1.0 - 2.0 * (o.y * o.y + o.z * o.z))
        if not all(map(math.isfinite, (pos.x, pos.y, yaw))):
            self._warn('truck', 'truck/pose not finite; ignored')
            return
        with self._cv:
            self.truck = (pos.x, pos.y, yaw)

    # --- the worker -------------------------------------------------------------------------
    def _next_pair(self):
        """Wait for a pair (a left and a right image of one stamp) that is due by the rate, the
        longest unused first; None to stop."""
        with self._cv:
            while True:
                if self._stop:
                    return None
                due = []
                for prefix in self.prefixes:
                    left = self.images.get((prefix, 'left'))
                    right = self.images.get((prefix, 'right'))
                    if left is None or right is None or \
                            left.header.stamp != right.header.stamp or \
                            (prefix, 'left') not in self.infos or \
                            (prefix, 'right') not in self.infos:
                        continue
                    t = stamp_s(left.header.stamp)
                    if self._stamps.went_back(prefix, t):  # sim time jumped back: a reset
                        self.bed.map.reset()
                        self.pile.map.reset()
                        self._last = {k: -math.inf for k in self.prefixes}
                        self._scan_last = {k: -math.inf for k in self._scan_last}
                        self.get_logger().info(f'sim time jumped back to {t:.2f} s ({prefix}); '
                                               'the maps are forgotten')
                    if t - self._last[prefix] >= 1.0 / self.p['rate'] - 1e-6:
                        due.append((self._last[prefix], prefix, t, left, right))
                for topic, scan in list(self._scans.items()):
                    t = stamp_s(scan.header.stamp)
                    if t < self._scan_last[topic] - 1.0:
                        self._scan_last[topic] = -math.inf
                    if t - self._scan_last[topic] >= 1.0 / self.p['scan_rate'] - 1e-6:
                        self._scan_last[topic] = t
                        del self._scans[topic]
                        return ('scan', topic, t, scan, self.joints.at(t), self.truck)
                if due:
                    _, prefix, t, left, right = min(due, key=lambda d: d[0])
                    self._last[prefix] = t
                    return (prefix, t, left, right, self.infos[(prefix, 'left')],
                            self.infos[(prefix, 'right')], self.joints.at(t), self.truck)
                self._cv.wait(0.5)

    def _loop(self) -> None:
        while True:
            job = self._next_pair()
            if job is None:
                return
            try:
                self._sweep_bucket()
                if job[0] == 'scan':
                    self._use_scan(*job[1:])
                else:
                    self._use(*job)
            except Exception as exc:  # noqa: BLE001 - keep mapping; say what went wrong
                self._warn('pair', f'stereo pair not used: {type(exc).__name__}: {exc}')

    def _sweep_bucket(self) -> None:
        """Sweep the bucket's box through the pile map at the joints' positions since the last
        sweep, every sweep_period of sim time (PileMap.sweep)."""
        if not self.p['bucket_sweep']:
            return
        step = self.p['sweep_period']
        with self._cv:
            newest = self.joints.latest()
            if newest is None:
                return
            t1 = newest[0]
            if t1 < self._swept_to - 1.0:        # sim time went back: a reset
                self._swept_to = -math.inf
            t0 = max(self._swept_to, t1 - self.joints.horizon + step)
            times = np.arange(t0 + step, t1 + 1e-9, step) if t1 > t0 else []
            qs = [(t, self.joints.at(t)) for t in times]
        m = self.machine
        for t, q in qs:
            if q is None:
                continue
            m.set_joints(q)
            centre, rot = m.bucket_pose()
            self.pile.sweep(centre, rot, t)
        if len(times):
            self._swept_to = float(times[-1])

    def _use_scan(self, topic: str, t: float, scan: LaserScan, q, truck) -> None:
        if q is None:
            return
        m = self.machine
        m.set_joints(q)
        site = 'laser_' + topic.rsplit('/', 1)[-1]
        pos, rot = m.site_pose(site)
        beams = scan_beams(scan.ranges, scan.angle_min, scan.angle_increment, scan.range_min,
                           scan.range_max, pos, rot, t)
        pts = beams.points
        pts = pts[~m.self_mask(pts, margin=self.p['mask_margin'])]
        self.pile.update(pts, truck, t, min_points=1, origin=pos)

    def _use(self, prefix, t, left, right, info_l, info_r, q, truck) -> None:
        if q is None:
            self._warn('nojoints', f'no joint state near the pair at t = {t:.2f} s; skipped')
            return
        cam, why = camera_from_info(info_l, info_r)
        if cam is None:
            self._warn('info', f'camera_info unusable: {why}')
            return
        gl, rgb, why = image_to_gray(left.encoding, left.width, left.height, left.step,
                                     left.data)
        gr, _, why_r = image_to_gray(right.encoding, right.width, right.height, right.step,
                                     right.data)
        if gl is None or gr is None:
            self._warn('image', f'image unusable: {why if gl is None else why_r}')
            return
        m = self.machine
        m.set_joints(q)
        # The boom's pair rides on the boom: its outline seen from on it covers the image, so
        # only the stick and the bucket are masked in its images (the 3D mask takes the rest).
        bodies = ('stick', 'bucket') if prefix.startswith('boom') else ('boom', 'stick',
                                                                        'bucket')
        margin = self.p['mask_margin']
        left_pose = m.optical_pose(f'{prefix}_left')
        pts, _, _ = stereo_cloud(self.matcher, cam, gl, gr, None, left_pose,
                                 m.optical_pose(f'{prefix}_right'), m, bodies=bodies,
                                 mask_margin=0.75 * margin)
        pts = pts[~m.self_mask(pts, margin=margin)]
        self.pile.update(pts, truck, t, origin=left_pose[0])
        pile = self.pile.map
        self.pile_pub.publish(_map_msg(pile, self.p['base_frame'], t, pile.volume(),
                                       pile.volume() * self.p['density']))
        if truck is not None:
            # Not the column under the bucket: over the bed, its load falls there.
            self.bed.update(pts[~under_bucket(m, pts)], truck, t)
            self.bed_pub.publish(_map_msg(self.bed.map, self.p['truck_frame'], t,
                                          self.bed.volume(), self.bed.mass(),
                                          self.bed.centre_offset()))
        self.pairs_used[prefix] += 1


def main(args=None) -> None:
    spin(lambda: [TerrainNode()], args=args, name='terrain')


if __name__ == '__main__':
    main()
