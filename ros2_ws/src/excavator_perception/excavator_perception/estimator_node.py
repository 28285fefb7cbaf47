"""The `truck_pose_estimator` node: the dump truck's pose and the dump goal from the sensors.

Subscribes (relative names, sensor-data QoS): scan/upper and scan/lower (the `scan_topics`
parameter), stereo/{left,right}/image_raw (or, with image_transport compressed,
image_raw/compressed) and camera_info, joint_states. Never reads sim/truck_pose (ground truth,
for evaluation only). A pair with the same pixels as the last while the cameras moved is
frozen (freeze.py): ignored, and an ERROR on /diagnostics ('stereo images frozen').
Publishes:
  stereo/points     sensor_msgs/PointCloud2 (base_link, voxel-filtered, x y z rgb)
  truck/pose        geometry_msgs/PoseWithCovarianceStamped, RELIABLE + TRANSIENT_LOCAL depth 1
  truck/load_goal   excavator_interfaces/LoadGoal, RELIABLE + TRANSIENT_LOCAL depth 1
  ~/lasers/pose, ~/stereo/pose   each sensor's own estimate (same type; for evaluation)
  perception/obstacles   excavator_interfaces/Obstacles, RELIABLE volatile depth 1: what the
                    lasers see that is neither ground, truck nor machine, as tracked upright
                    cylinders (obstacles.ObstacleTracker), heights from the stereo cloud;
                    one message per laser cycle the laser thread processes, empty when
                    nothing is there, stamped with the scans' stamp

This node is wiring only. What the threads share (pending scans and images, joint history,
each sensor's last estimate, what was published, the counters) has one owner, a
`tracker.TruckTracker` with its own lock: it groups the scans into sweeps, pairs the images,
ages the priors, gates the fusion and forgets on a jump back in time (see its docstring).

Threads. The executor's callbacks only hand messages to the tracker. A laser thread takes the
newest sweep (one scan per scan topic with the same stamp), at most `rate` times a second of
sim time, fits the truck and publishes at once, stamped with the scans' stamp. A stereo thread,
at a lower OS priority, takes the newest image pair only (older ones are dropped), makes the
cloud, fits, and hands its estimate to the tracker, which fuses it with the laser estimates
while it is fresh (`stereo_max_age`). When no laser estimate has been published for
`scan_timeout` of sim time (lasers off, silent or not seeing the truck), the stereo estimate
is published on its own. OpenCV's and open3d's heavy calls release Python's GIL, so the stereo
work does not hold up the lasers. Each thread has its own machine model and fitter.

When no truck is seen, or the fit fails a check, nothing is published (the latched messages
keep their old stamps: a reader sees them age) and the reason is logged, throttled.

Obstacles. After the truck's estimate is out (so that they do not delay it), the laser thread
hands the same points (base_link, self-filtered) to its ObstacleTracker with the truck's pose
(the new estimate, else the prior the fit was given, else none: then the truck is an obstacle
like any other) and the newest stereo cloud, and publishes perception/obstacles, also when the
truck fit failed. The stereo thread keeps its cloud for the heights; while the truck is out of
the cameras' view (the pair would be skipped) it still makes the cloud, without a truck fit,
when a reported obstacle of unmeasured height is in view.
"""
import math
import os
import threading
import time
from typing import Dict, List, Optional, Tuple

from excavator_common.diagnostics import Diagnostics, expected_rate
from excavator_common.images import decode as decode_compressed
from excavator_common.params import choice_check, declare, length_check, Param
from excavator_common.qos import LATCHED, NEWEST, reliable, SENSOR
from excavator_common.spin import spin
from excavator_common.timeutil import stamp_s, to_stamp
from excavator_interfaces.msg import LoadGoal, Obstacles
from geometry_msgs.msg import PoseWithCovarianceStamped, TransformStamped
import numpy as np
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, JointState, LaserScan
from sensor_msgs.msg import PointCloud2, PointField
from tf2_msgs.msg import TFMessage

from .freeze import digest, FreezeConfig, FreezeDetector
from .goal import GoalConfig, GoalPlanner
from .laser import Beams, check_ranges, check_scan, scan_beams
from .machine import joints_from_state, MachineModel
from .obstacles import CameraView, ObstacleConfig, ObstacleTracker, StereoCloud
from .stereo import camera_from_info, cloud_fields, image_to_gray, MatcherConfig
from .stereo import footprint_in_view, machine_masks, stereo_cloud, StereoMatcher
from .tracker import Pair, Sweep, TrackerConfig, TruckTracker
from .truck import Estimate, laser_config, stereo_config, TruckFitter
from .truck_model import TruckModel

# Roll and pitch are not estimated: the truck stands on the flat site. Their variance [rad^2]
# in the 6x6 covariance says how far from flat it may be.
TILT_VAR = math.radians(1.0) ** 2
# The parameters that the tracker decides with (TrackerConfig's fields of the same names).
TRACKER_PARAMS = ('rate', 'max_latency', 'scan_sync', 'scan_timeout', 'stereo_rate',
                  'stereo_max_age', 'prior_max_age', 'view_max_age', 'stereo_skip_out_of_view',
                  'fuse_gate', 'joint_timeout')
# The obstacle parameters: node parameter -> ObstacleConfig field (ground_height and max_range
# are shared with the truck fits, and read at start).
OBSTACLE_PARAMS = {f'obstacle_{name}': name for name in (
    'cluster_gap', 'min_points', 'max_radius', 'truck_margin', 'radius_margin', 'gate',
    'timeout', 'min_hits', 'accel_noise', 'position_noise', 'assumed_height',
    'stereo_max_age', 'stereo_min_points', 'height_margin', 'column_gap', 'moving_distance')}


class EstimatorNode(Node):
    """A thin layer over the perception cores."""

    def __init__(self, **kwargs):
        super().__init__('truck_pose_estimator', **kwargs)
        p = declare(self, [
            Param('base_frame', 'base_link', "frame of the outputs (the machine's base)"),
            Param('truck_frame', 'truck', 'child frame of the estimate on /tf (base_frame -> '
                  'truck_frame)'),
            Param('use_lasers', True, 'use the planar lasers', read_only=True),
            Param('use_stereo', True, 'use the stereo camera', read_only=True),
            Param('image_transport', 'raw', 'the stereo images: raw (stereo/{left,right}/'
                  'image_raw) or compressed (.../image_raw/compressed, PNG or JPEG; PNG is '
                  'lossless)', read_only=True, check=choice_check(('raw', 'compressed'))),
            Param('scan_topics', ['scan/upper', 'scan/lower', 'scan/low'], 'laser scan topics; '
                  "each scan's frame_id names its site in the description model",
                  read_only=True),
            Param('rate', 20.0, 'highest rate of laser estimates, in sim time', 'Hz', 0.5,
                  100.0),
            Param('max_latency', 0.1, 'scans that waited longer than this (wall time) before '
                  'the laser thread got to them are dropped', 's', 0.01, 5.0),
            Param('scan_sync', 0.02, 'wall time to wait for the other scans of a stamp', 's',
                  0.0, 0.5),
            Param('scan_timeout', 0.5, 'sim time without a laser estimate after which stereo '
                  'estimates are published on their own', 's', 0.05, 10.0),
            Param('stereo_rate', 5.0, 'highest rate of stereo processing, in sim time', 'Hz',
                  0.1, 30.0),
            Param('stereo_skip_out_of_view', True, 'skip stereo pairs while a fresh laser '
                  "estimate puts the whole truck outside the cameras' view"),
            Param('stereo_max_age', 1.0, 'a stereo estimate older than this (sim time) is not '
                  'fused with a laser estimate', 's', 0.0, 10.0),
            Param('prior_max_age', 2.0, 'a previous estimate older than this (sim time) no '
                  'longer seeds a fit; the fit then searches from scratch', 's', 0.0, 60.0),
            Param('view_max_age', 0.5, 'a laser estimate older than this (sim time) no longer '
                  "decides that the truck is out of the cameras' view", 's', 0.0, 10.0),
            Param('left_camera', 'stereo_left', 'left camera of the description model',
                  read_only=True),
            Param('right_camera', 'stereo_right', 'right camera of the description model',
                  read_only=True),
            Param('publish_points', True, 'publish stereo/points'),
            Param('points_voxel', 0.05, 'voxel size of the stereo cloud', 'm', 0.01, 1.0),
            Param('self_filter_margin', 0.15, "points this close to the machine's own geoms "
                  'are the machine', 'm', 0.0, 1.0),
            Param('image_mask_margin', 0.1, "growth of the arm's outline when it is masked "
                  'out of the images', 'm', 0.0, 1.0),
            Param('ground_height', 0.3, 'points at or below this height are ground', 'm', 0.0,
                  1.0),
            Param('max_range', 20.0, 'points farther from the swing axis are ignored', 'm',
                  2.0, 60.0),
            Param('num_disparities', 96, 'SGBM disparity range (multiple of 16)', 'px', 16,
                  256, check=lambda v: None if v % 16 == 0 else 'must be a multiple of 16'),
            Param('block_size', 5, 'SGBM window (odd)', 'px', 1, 21,
                  check=lambda v: None if v % 2 == 1 else 'must be odd'),
            Param('min_contrast', 0.5, 'mean |dI/dx| in a 7x7 window below which a pixel is '
                  'textureless', 'grey levels/px', 0.0, 50.0),
            Param('max_depth', 16.0, 'stereo points farther from the camera are ignored', 'm',
                  2.0, 100.0),
            Param('stereo_freeze_travel', 0.05, 'the same pixels while a camera moves this far: '
                  'its images are frozen, and ignored', 'm', 0.001, 10.0, read_only=True),
            Param('stereo_freeze_turn', 0.0175, 'the same pixels while a camera turns this much: '
                  'its images are frozen, and ignored', 'rad', 1e-4, 1.0, read_only=True),
            Param('stereo_threads', 1, 'OpenCV threads (0: its default)', '', 0, 16,
                  read_only=True),
            Param('laser_min_fitness', 0.85, "share of a cluster's laser points that must fit",
                  '', 0.0, 1.0),
            Param('laser_max_rmse', 0.03, 'largest inlier RMS of a laser fit', 'm', 0.001,
                  1.0),
            Param('stereo_min_fitness', 0.8, "share of a cluster's stereo points that must "
                  'fit', '', 0.0, 1.0),
            Param('stereo_max_rmse', 0.09, 'largest inlier RMS of a stereo fit', 'm', 0.001,
                  1.0),
            Param('max_position_std', 0.25, 'a fit whose position std is larger is not '
                  'reported', 'm', 0.001, 10.0),
            Param('max_yaw_std', 0.06, 'a fit whose yaw std is larger is not reported', 'rad',
                  1e-4, 1.0),
            Param('q_dump', 0.6, 'bucket pitch at the dump goal (steep enough that the load '
                  'falls out at once)', 'rad', 0.0, math.pi),
            Param('q_carry', 2.95, 'bucket pitch it comes over the truck with: the clearance '
                  'holds at every pitch from this to q_dump', 'rad', 0.0, math.pi),
            Param('clearance', 0.3, "the bucket's lowest point over the bed walls' top",
                  'm', 0.0, 3.0),
            Param('min_clearance', 0.2, 'least clearance tried when the goal is out of reach',
                  'm', 0.0, 3.0),
            Param('max_raise', 1.0, 'most extra clearance tried when out of reach', 'm', 0.0,
                  3.0),
            Param('max_shift', 1.0, "most the dump point may move off the bed's centre", 'm',
                  0.0, 3.0),
            Param('comfort_radius', 5.0, 'dump points with the pivot nearer the swing axis are '
                  'moved out where the bed allows', 'm', 0.0, 10.0),
            expected_rate('expected_joint_state_rate', 100.0, '/joint_states'),
            expected_rate('expected_scan_rate', 40.0, 'each scan topic'),
            # Only the newest image is kept: what stereo_rate needs is enough.
            expected_rate('expected_image_rate', 5.0, 'stereo/left/image_raw'),
            Param('stats_period', 10.0, 'wall time between the rate/latency log lines (0: '
                  'never)', 's', 0.0, 3600.0),
            Param('thread_niceness', 5, "how much lower the stereo thread's OS priority is",
                  '', 0, 19, read_only=True),
            Param('joint_timeout', 0.1, 'a sensor stamp this much newer than the newest joint '
                  'state still uses it', 's', 0.0, 1.0),
            Param('fuse_gate', 16.3, 'Mahalanobis^2 above which lasers and stereo disagree',
                  '', 1.0, 1000.0),
            Param('truck_model_spacing', [0.01, 0.04], 'model sample spacing: laser outline, '
                  'stereo surface', 'm', check=length_check(2)),
            # perception/obstacles (obstacles.ObstacleConfig's fields without the prefix)
            Param('obstacle_cluster_gap', 0.3, 'laser points closer than this are one '
                  'obstacle', 'm', 0.01, 5.0),
            Param('obstacle_min_points', 3, 'laser points an obstacle needs (fewer: noise)', '',
                  1, 1000),
            Param('obstacle_max_radius', 1.0, 'wider clusters are cut into cylinders of this '
                  'radius', 'm', 0.05, 10.0),
            Param('obstacle_truck_margin', 0.3, "growth of the perceived truck's footprint: "
                  'points in it are the truck, not obstacles', 'm', 0.0, 3.0),
            Param('obstacle_radius_margin', 0.1, 'growth of each published radius', 'm', 0.0,
                  2.0),
            Param('obstacle_gate', 1.0, "a detection this near a track's prediction is that "
                  'track', 'm', 0.05, 10.0),
            Param('obstacle_timeout', 1.0, 'a track unseen this long (sim time) is dropped', 's',
                  0.01, 60.0),
            Param('obstacle_min_hits', 3, 'laser cycles a track must be seen in before it is '
                  'published', '', 1, 100),
            Param('obstacle_accel_noise', 2.0, "std of the tracks' white acceleration (the "
                  'velocity filter)', 'm/s^2', 0.0, 50.0),
            Param('obstacle_position_noise', 0.03, "std of a fitted cylinder's centre", 'm',
                  0.001, 1.0),
            Param('obstacle_assumed_height', 10.0, 'height published where no sensor saw an '
                  "obstacle's top", 'm', 0.1, 100.0),
            Param('obstacle_stereo_max_age', 1.0, 'older stereo clouds (sim time) give no '
                  'heights', 's', 0.0, 10.0),
            Param('obstacle_stereo_min_points', 10, "stereo points over an obstacle's footprint "
                  'needed for its height', '', 1, 100000),
            Param('dig_zones', [0.0], 'circles x, y, radius [m] in base_link where the machine '
                  'digs (the soil pile; people are kept out by the site): echoes there are '
                  'soil, not obstacles; [0.0]: none', read_only=True,
                  check=lambda v: None if len(v) == 1 or len(v) % 3 == 0 else
                  f'dig_zones takes x, y, radius triples, got {len(v)} values'),
            Param('obstacle_height_margin', 0.25, 'added to the top seen by stereo (its cloud '
                  'loses about 0.1 m of the top edge)', 'm', 0.0, 2.0),
            Param('obstacle_column_gap', 0.5, "stereo points over an obstacle's footprint count "
                  'from the ground up to the first vertical gap wider than this (what hangs '
                  'above it, the bucket passing over, is not its top)', 'm', 0.01, 10.0),
            Param('obstacle_moving_distance', 0.5, "a track's velocity is published once it has "
                  'moved this far from where it was first seen (before: 0)', 'm', 0.0, 10.0),
        ])
        self.p = p
        self.base_frame = p['base_frame']
        self.truck_frame = p['truck_frame']
        self.add_post_set_parameters_callback(self._on_params)
        if not (p['use_lasers'] or p['use_stereo']):
            raise ValueError('use_lasers and use_stereo are both false: nothing to estimate '
                             'from')
        if not p['scan_topics'] and p['use_lasers']:
            raise ValueError('scan_topics is empty; name at least one scan topic or set '
                             'use_lasers:=false')
        fit_common = dict(ground_height=p['ground_height'], max_range=p['max_range'],
                          max_position_std=p['max_position_std'], max_yaw_std=p['max_yaw_std'])
        self.laser_cfg = laser_config(min_fitness=p['laser_min_fitness'],
                                      max_rmse=p['laser_max_rmse'],
                                      **fit_common)
        self.stereo_cfg = stereo_config(min_fitness=p['stereo_min_fitness'],
                                        max_rmse=p['stereo_max_rmse'], **fit_common)
        spacing = p['truck_model_spacing']
        self.laser_cfg.icp_stages = tuple(
            (d, v, max(s, spacing[0])) for d, v, s in self.laser_cfg.icp_stages)
        self.stereo_cfg.icp_stages = tuple(
            (d, v, max(s, spacing[1])) for d, v, s in self.stereo_cfg.icp_stages)
        # One model instance per thread: MuJoCo data and pinocchio buffers are not shared.
        self.laser_machine = MachineModel()
        self.stereo_machine = MachineModel()
        self.laser_fitter = TruckFitter(TruckModel(), self.laser_cfg, 'lasers')
        self.stereo_fitter = TruckFitter(TruckModel(), self.stereo_cfg, 'stereo')
        self.goal_planner = GoalPlanner(GoalConfig(
            q_dump=p['q_dump'], q_carry=p['q_carry'], clearance=p['clearance'],
            min_clearance=p['min_clearance'],
            max_raise=p['max_raise'], max_shift=p['max_shift'],
            comfort_radius=p['comfort_radius']), truck=self.laser_fitter.model)
        self.wall_top = self.laser_fitter.model.wall_top
        # Used by the laser thread; the stereo thread only looks at it, under _obstacle_lock.
        self.obstacles = ObstacleTracker(self._obstacle_config(),
                                         footprint=self.laser_fitter.model.footprint)
        zones = list(p['dig_zones'])
        if len(zones) >= 3:
            self.obstacles.zones = np.asarray(zones, dtype=float).reshape(-1, 3)
        self._obstacle_lock = threading.Lock()
        self._stereo_cloud: Optional[StereoCloud] = None  # the newest, for the heights
        for cam in (p['left_camera'], p['right_camera']):
            try:
                self.laser_machine.optical_pose(cam)
            except KeyError as exc:  # a bad parameter: say so and end (excavator_common.spin)
                raise ValueError(f'{exc.args[0]}; set left_camera and right_camera to cameras '
                                 'of the model') from None
        self.matcher = StereoMatcher(MatcherConfig(
            num_disparities=p['num_disparities'], block_size=p['block_size'],
            min_contrast=p['min_contrast'], max_depth=p['max_depth'],
            threads=p['stereo_threads']))

        self.scan_topics = list(p['scan_topics']) if p['use_lasers'] else []
        self.tracker = TruckTracker(
            self.scan_topics,
            TrackerConfig(**{name: p[name] for name in TRACKER_PARAMS}))
        # The goal planner's kinematics must not be shared between threads, and publications
        # leave in the order the tracker decided them: both threads publish under this lock.
        # It guards no estimator state (the tracker owns that).
        self._out_lock = threading.Lock()
        self._warned: Dict[str, float] = {}
        self._stats_t = time.monotonic()

        self.pose_pub = self.create_publisher(PoseWithCovarianceStamped, 'truck/pose', LATCHED)
        # The estimate as a transform too, on the one /tf (tf2's QoS: reliable, depth 100).
        self.tf_pub = self.create_publisher(TFMessage, '/tf', reliable(100))
        self.goal_pub = self.create_publisher(LoadGoal, 'truck/load_goal', LATCHED)
        self.sensor_pubs = {
            'lasers': self.create_publisher(PoseWithCovarianceStamped, '~/lasers/pose',
                                            LATCHED),
            'stereo': self.create_publisher(PoseWithCovarianceStamped, '~/stereo/pose',
                                            LATCHED)}
        self.points_pub = self.create_publisher(PointCloud2, 'stereo/points', SENSOR)
        self.obstacles_pub = self.create_publisher(Obstacles, 'perception/obstacles',
                                                   reliable(1))
        self.create_subscription(JointState, 'joint_states', self._on_joints, SENSOR)
        for topic in self.scan_topics:
            self.create_subscription(LaserScan, topic,
                                     lambda msg, t=topic: self._on_scan(t, msg), SENSOR)
        if p['use_stereo']:
            # Only the newest image of each side is ever used (NEWEST: best effort, depth 1).
            compressed = p['image_transport'] == 'compressed'
            for side in ('left', 'right'):
                topic = f'stereo/{side}/image_raw' + ('/compressed' if compressed else '')
                self.create_subscription(CompressedImage if compressed else Image, topic,
                                         lambda msg, s=side: self._on_image(s, msg), NEWEST)
                self.create_subscription(CameraInfo, f'stereo/{side}/camera_info',
                                         lambda msg, s=side: self._on_info(s, msg), SENSOR)
        # /diagnostics: input rates (sim time), fit latencies (wall time, arrival to result),
        # and every input that was ignored, with its reason.
        self.diag = Diagnostics(self)
        self.joint_rate = self.diag.rate('joint_states rate', p['expected_joint_state_rate'])
        self.scan_rates = {topic: self.diag.rate(f'{topic} rate', p['expected_scan_rate'])
                           for topic in self.scan_topics}
        self.image_rate = (self.diag.rate('stereo/left/image_raw rate', p['expected_image_rate'])
                           if p['use_stereo'] else None)
        self.laser_latency = (self.diag.latency('laser estimate latency', warn_s=0.25,
                                                error_s=1.0) if self.scan_topics else None)
        self.stereo_latency = (self.diag.latency('stereo estimate latency', warn_s=1.0,
                                                 error_s=5.0) if p['use_stereo'] else None)
        self.obstacle_time = (self.diag.latency('obstacle extraction time', warn_s=0.02,
                                                error_s=0.1) if self.scan_topics else None)
        self.ignored = self.diag.drops('inputs ignored', word='ignored')
        # Frozen images are a sensor failure (freeze.py): ERROR while any is in the window.
        self.frozen = (self.diag.drops('stereo images frozen', warn=1, error=1,
                                       word='frozen') if p['use_stereo'] else None)
        self.freeze = FreezeDetector(FreezeConfig(min_travel=p['stereo_freeze_travel'],
                                                  min_turn=p['stereo_freeze_turn']))
        self.late = self.diag.drops('late sweeps dropped (machine too busy)')
        self._threads: List[threading.Thread] = []
        if self.scan_topics:
            self._threads.append(threading.Thread(target=self._laser_loop, name='lasers',
                                                  daemon=True))
        if p['use_stereo']:
            self._threads.append(threading.Thread(target=self._stereo_loop, name='stereo',
                                                  daemon=True))
        if p['stats_period'] > 0.0:
            self.create_timer(p['stats_period'], self._log_stats,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))

    def start(self) -> None:
        """Start the laser and stereo threads (excavator_common.spin calls this)."""
        for th in self._threads:
            th.start()
        sources = []
        if self.scan_topics:
            sources.append(f'{", ".join(self.scan_topics)} at up to {self.p["rate"]:g} Hz')
        if self.p['use_stereo']:
            sources.append(f'stereo at up to {self.p["stereo_rate"]:g} Hz')
        self.get_logger().info(f'estimating the truck from {" and ".join(sources)} (sim time); '
                               f'outputs in {self.base_frame}')

    def stop(self) -> None:
        """End the threads (excavator_common.spin calls this before destroy_node)."""
        self.tracker.stop()
        for th in self._threads:
            if th.is_alive():
                th.join(timeout=5.0)

    # --- parameters -----------------------------------------------------------------------------
    def _on_params(self, changes) -> None:
        for change in changes:
            if change.name in self.p:
                self.p[change.name] = change.value
            if change.name in TRACKER_PARAMS:
                self.tracker.configure(**{change.name: change.value})
        if any(change.name in OBSTACLE_PARAMS for change in changes):
            cfg = self._obstacle_config()
            with self._obstacle_lock:
                self.obstacles.cfg = cfg

    def _obstacle_config(self) -> ObstacleConfig:
        p = self.p
        return ObstacleConfig(ground_height=p['ground_height'], max_range=p['max_range'],
                              **{field: p[name] for name, field in OBSTACLE_PARAMS.items()})

    # --- warnings ---------------------------------------------------------------------------
    def warn(self, key: str, text: str, period: float = 5.0, dropped: bool = True) -> None:
        """Warn at most once per `period` [s] of wall time for each kind of problem; count
        each call (an input ignored, unless not `dropped`) on /diagnostics."""
        if dropped:
            self.ignored.add(text)
        now = time.monotonic()
        if now - self._warned.get(key, -math.inf) >= period:
            self._warned[key] = now
            self.get_logger().warning(text)

    def note(self, key: str, text: str, period: float = 5.0) -> None:
        now = time.monotonic()
        if now - self._warned.get(key, -math.inf) >= period:
            self._warned[key] = now
            self.get_logger().info(text)

    def _log_stats(self) -> None:
        now = time.monotonic()
        period = max(now - self._stats_t, 1e-6)
        self._stats_t = now
        stats = self.tracker.take_stats()
        used = (['lasers'] if self.scan_topics else []) + \
            (['stereo'] if self.p['use_stereo'] else [])
        self.get_logger().info('; '.join(stats[k].line(k, period) for k in used))

    # --- callbacks: hand over only ----------------------------------------------------------
    def _on_joints(self, msg: JointState) -> None:
        try:
            q = joints_from_state(msg.name, msg.position)
            if q is None or not np.all(np.isfinite(q)):
                self.warn('joints', 'joint_states without finite positions of swing_joint, '
                          'boom_joint, stick_joint and bucket_joint; ignored (names: '
                          f'{list(msg.name)})')
                return
            t = stamp_s(msg.header.stamp)
            self.joint_rate.tick(t)
            self.tracker.add_joints(t, q)
        except Exception as exc:  # noqa: BLE001 - never let a callback raise
            self.warn('joints-exc', f'joint_states message ignored: {exc}')

    def _on_scan(self, topic: str, msg: LaserScan) -> None:
        try:
            t = stamp_s(msg.header.stamp)
            self.scan_rates[topic].tick(t)
            self.tracker.add_scan(topic, t, msg, time.monotonic())
        except Exception as exc:  # noqa: BLE001
            self.warn('scan-exc', f'{topic} message ignored: {exc}')

    def _on_image(self, side: str, msg: Image) -> None:
        try:
            t = stamp_s(msg.header.stamp)
            if side == 'left':
                self.image_rate.tick(t)
            self.tracker.add_image(side, t, msg, time.monotonic())
        except Exception as exc:  # noqa: BLE001
            self.warn('image-exc', f'stereo/{side}/image_raw message ignored: {exc}')

    def _on_info(self, side: str, msg: CameraInfo) -> None:
        try:
            self.tracker.add_info(side, msg)
        except Exception as exc:  # noqa: BLE001
            self.warn('info-exc', f'stereo/{side}/camera_info message ignored: {exc}')

    # --- the laser thread -------------------------------------------------------------------
    def _laser_loop(self) -> None:
        while True:
            sweep = self.tracker.next_sweep(time.monotonic)
            if sweep is None:
                return
            try:
                self._laser_step(sweep)
            except Exception as exc:  # noqa: BLE001 - keep estimating; say what went wrong
                if not rclpy.ok():
                    return
                self.warn('laser-exc', f'laser estimate failed: {type(exc).__name__}: {exc}')

    def _laser_step(self, sweep: Sweep) -> None:
        t = sweep.t
        turn = self.tracker.laser_turn(t, sweep.arrival, time.monotonic())
        if turn.forgot:
            self.get_logger().info(f'sim time jumped back to {t:.3f} s; forgetting the '
                                   'previous estimates')
            self._stereo_cloud = None  # (the obstacle tracks forget by themselves)
        if turn.reason == 'late':
            self.late.add(f'scans at t = {t:.3f} s waited {turn.waited * 1e3:.0f} ms')
            self.warn('late', f'scans at t = {t:.3f} s waited {turn.waited * 1e3:.0f} ms (more '
                      f'than max_latency {self.p["max_latency"] * 1e3:.0f} ms) and were '
                      'dropped; the machine is too busy for this rate: lower the rate parameter',
                      dropped=False)
        if not turn.go:
            return
        scans = [(topic, msg, ranges) for topic, msg, ranges in
                 (self._checked(topic, msg) for topic, msg in sorted(sweep.scans.items()))
                 if ranges is not None]
        if not scans:
            return
        q, newest = self.tracker.joints_at(t)
        if q is None:
            self.warn('no-joints', f"no joint state at the scans' stamp {t:.3f} s (newest: "
                      f'{"none" if newest is None else f"{newest:.3f} s"}); is joint_states '
                      'published with the same clock?')
            return
        m = self.laser_machine
        m.set_joints(q)
        beams: List[Beams] = []
        eyes = []
        for topic, msg, ranges in scans:
            b = self._beams(msg, ranges, m, t)
            beams.append(b)
            eyes.append((b.origin, b.height))
        points = np.concatenate([b.points for b in beams])
        # The prior (the lasers' own last estimate, else a fresh stereo one) seeds the fit and
        # settles what the lasers alone cannot (which end of a truck seen end-on has the cab).
        est, why = self.laser_fitter.fit(points, eyes, beams, turn.prior, t)
        if est is None:
            self.tracker.count('lasers', 'rejected')
            self.note('laser-none', f'lasers: no truck estimate at t = {t:.2f} s: {why}')
            truck = turn.prior
        else:
            self._publish_sensor(est)
            with self._out_lock:
                fused, how = self.tracker.laser_estimate(est)
                if 'disagree' in how:
                    self.warn('disagree', f'truck estimates: {how}', dropped=False)
                self._publish(fused)
            took = time.monotonic() - sweep.arrival
            self.laser_latency.add(took)
            self.tracker.count('lasers', 'count', took)
            truck = fused
        beam_angle = max(abs(msg.angle_increment) for _, msg, _ in scans)
        self._obstacle_step(t, points, np.array([b.origin for b in beams]), truck, beam_angle,
                            [(b.origin, b.dirs, b.ranges) for b in beams])

    def _obstacle_step(self, t: float, points: np.ndarray, origins: np.ndarray,
                       truck: Optional[Estimate], beam_angle: float, scans=None) -> None:
        """Obstacles from this cycle's laser points; publish perception/obstacles."""
        start = time.monotonic()
        pose = None if truck is None else (truck.x, truck.y, truck.yaw)
        try:
            with self._obstacle_lock:
                found = self.obstacles.update(t, points, origins, pose, self._stereo_cloud,
                                              beam_angle if beam_angle > 0.0 else None,
                                              scans)
        except Exception as exc:  # noqa: BLE001 - the truck's estimate is out; say what failed
            self.warn('obstacles', f'no obstacles at t = {t:.3f} s: {type(exc).__name__}: '
                      f'{exc}')
            return
        msg = Obstacles()
        msg.header.stamp = to_stamp(t)
        msg.header.frame_id = self.base_frame
        msg.id = [int(o.id) for o in found]
        msg.x = [o.x for o in found]
        msg.y = [o.y for o in found]
        msg.radius = [o.radius for o in found]
        msg.height = [o.height for o in found]
        msg.height_measured = [o.height_measured for o in found]
        msg.vx = [o.vx for o in found]
        msg.vy = [o.vy for o in found]
        self.obstacles_pub.publish(msg)
        self.obstacle_time.add(time.monotonic() - start)

    def _keep_stereo(self, t: float, cloud: np.ndarray, cam, m: MachineModel,
                     left: Tuple[np.ndarray, np.ndarray],
                     right: Tuple[np.ndarray, np.ndarray]) -> None:
        """Keep the cloud for the obstacles' heights, with what each camera could see: the
        machine's masked outline (the same masks stereo_cloud matched without). Only while
        there are tracks (the masks cost a few ms)."""
        with self._obstacle_lock:
            wanted = bool(self.obstacles.tracks)
        if not wanted:
            self._stereo_cloud = None
            return
        hidden = machine_masks(m, cam, (left, right), margin=self.p['image_mask_margin'])
        cams = [CameraView(cam.fx, cam.fy, cx, cam.cy, cam.width, cam.height, pos, rot, mask)
                for cx, (pos, rot), mask in zip((cam.cx, cam.cx_right), (left, right), hidden)]
        self._stereo_cloud = StereoCloud(t, cloud, cams)

    def _obstacles_in_view(self, cam, pos: np.ndarray, rot: np.ndarray) -> bool:
        """Is a published obstacle of unmeasured height in the camera's view?"""
        with self._obstacle_lock:
            wanted = self.obstacles.unmeasured()
            top = self.obstacles.cfg.assumed_height
        return any(footprint_in_view(x, y, 0.0, np.array([[-r, r], [-r, r]]), top, cam, pos,
                                     rot) for x, y, r in wanted)

    def _checked(self, topic: str, msg: LaserScan) -> Tuple[str, LaserScan, Optional[np.ndarray]]:
        """(topic, msg, ranges), ranges None (and a throttled warning) if the scan is unusable."""
        why = check_scan(len(msg.ranges), msg.angle_min, msg.angle_max, msg.angle_increment,
                         msg.range_min, msg.range_max)
        ranges = np.asarray(msg.ranges, dtype=float)
        if why is None:
            why = check_ranges(ranges)
        if why is None and not self.laser_machine.has_site(msg.header.frame_id):
            why = (f'its frame_id {msg.header.frame_id!r} is not a site of the description model '
                   f"{self.laser_machine.path.name} (expected e.g. 'laser_upper')")
        if why is not None:
            self.warn(f'scan-{topic}-{why[:20]}', f'{topic}: scan ignored: {why}')
            return topic, msg, None
        return topic, msg, ranges

    def _beams(self, msg: LaserScan, ranges: np.ndarray, m: MachineModel, t: float) -> Beams:
        site = msg.header.frame_id
        origin, rot = m.site_pose(site)
        b = scan_beams(ranges, msg.angle_min, msg.angle_increment, msg.range_min,
                       msg.range_max, origin, rot, t, site)
        on_machine = m.self_mask(b.points, self.p['self_filter_margin'])
        if on_machine.any():  # beams that hit the machine say nothing about the truck
            keep = np.ones(len(b.ranges), dtype=bool)
            keep[np.nonzero(b.echo)[0][on_machine]] = False
            b = Beams(b.stamp, b.frame_id, b.origin, b.dirs[keep], b.ranges[keep],
                      b.echo[keep])
        return b

    # --- the stereo thread ------------------------------------------------------------------
    def _stereo_loop(self) -> None:
        try:
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(),
                           os.getpriority(os.PRIO_PROCESS, 0) + self.p['thread_niceness'])
        except (AttributeError, OSError):
            pass  # not Linux, or not allowed: run at the same priority
        while True:
            pair = self.tracker.next_pair()
            if pair is None:
                return
            try:
                self._stereo_step(pair)
            except Exception as exc:  # noqa: BLE001
                if not rclpy.ok():
                    return
                self.warn('stereo-exc', f'stereo estimate failed: {type(exc).__name__}: {exc}')

    def _stereo_step(self, pair: Pair) -> None:
        t = pair.t
        if not self.tracker.stereo_due(t):
            return
        images = []
        for side, msg in (('left', pair.left), ('right', pair.right)):
            if isinstance(msg, CompressedImage):
                rgb, why = decode_compressed(msg.format, msg.data)
                if rgb is not None:
                    h, w = rgb.shape[:2]
                    gray, rgb, why = image_to_gray('rgb8', w, h, 3 * w, rgb.reshape(-1))
                else:
                    gray = None
            else:
                gray, rgb, why = image_to_gray(msg.encoding, msg.width, msg.height, msg.step,
                                               msg.data)
            if gray is None:
                self.warn(f'image-{side}-{why[:16]}', f'stereo/{side}/image_raw ignored: {why}')
                return
            images.append((gray, rgb))
        if pair.infos[0] is None or pair.infos[1] is None:
            self.warn('no-info', 'stereo images without camera_info on both sides yet; '
                      'waiting for stereo/{left,right}/camera_info')
            return
        cam, why = camera_from_info(*pair.infos)
        if cam is None:
            self.warn(f'info-{why[:16]}', f'stereo camera_info unusable: {why}')
            return
        for side, (gray, _) in zip(('left', 'right'), images):
            if gray.shape != (cam.height, cam.width):
                self.warn(f'size-{side}', f'stereo/{side}/image_raw is {gray.shape[1]}x'
                          f'{gray.shape[0]} but camera_info says {cam.width}x{cam.height}; '
                          'pair ignored')
                return
        turn = self.tracker.stereo_turn(t)
        q, _ = self.tracker.joints_at(t)
        if q is None:
            self.warn('no-joints-stereo', f"no joint state at the images' stamp {t:.3f} s")
            return
        m = self.stereo_machine
        m.set_joints(q)
        pl, rl = m.optical_pose(self.p['left_camera'])
        pr, rr = m.optical_pose(self.p['right_camera'])
        frozen = self.freeze.update(t, digest(pair.left.data, pair.right.data), pl, rl)
        if frozen is not None:
            self.frozen.add(f'stereo/left/image_raw, stereo/right/image_raw: {frozen}')
            self.warn('stereo-frozen', f'stereo: {frozen}', dropped=False)
            self.tracker.count('stereo', 'rejected')
            return
        known = turn.view
        heights_only = False  # the truck is out of view: a cloud for obstacle heights only
        if known is not None:
            model = self.stereo_fitter.model
            if not footprint_in_view(known.x, known.y, known.yaw, model.footprint, model.top,
                                     cam, pl, rl):
                if not self._obstacles_in_view(cam, pl, rl):
                    self.tracker.count('stereo', 'skipped')
                    return
                heights_only = True
        model_b = float(np.linalg.norm(pl - pr))
        if abs(model_b - cam.baseline) > 0.01:
            self.warn('baseline', f'camera_info baseline {cam.baseline:.3f} m differs from the '
                      f"description model's {model_b:.3f} m; using camera_info's",
                      dropped=False)
        cloud, colours, view = stereo_cloud(
            self.matcher, cam, images[0][0], images[1][0], images[0][1], (pl, rl), (pr, rr), m,
            self.p['image_mask_margin'], self.p['points_voxel'])
        if self.p['publish_points']:
            self._publish_points(t, cloud, colours)
        cloud = cloud[~m.self_mask(cloud, self.p['self_filter_margin'])]
        try:
            self._keep_stereo(t, cloud, cam, m, (pl, rl), (pr, rr))
        except Exception as exc:  # noqa: BLE001 - never at the truck fit's expense
            self._stereo_cloud = None
            self.warn('obstacles-stereo', f'stereo cloud at t = {t:.3f} s not kept for the '
                      f'obstacle heights: {type(exc).__name__}: {exc}', dropped=False)
        if heights_only:
            self.tracker.count('stereo', 'skipped')
            return
        est, why = self.stereo_fitter.fit(cloud, [(pl, pl[2])], [view], turn.prior, t)
        if est is None:
            self.tracker.count('stereo', 'rejected')
            self.note('stereo-none', f'stereo: no truck estimate at t = {t:.2f} s: {why}')
            return
        self._publish_sensor(est)
        with self._out_lock:
            alone = self.tracker.stereo_estimate(est, turn.epoch)
            if alone is not None:
                self._publish(alone)
        took = time.monotonic() - pair.arrival
        self.stereo_latency.add(took)
        self.tracker.count('stereo', 'count', took)

    # --- outputs ----------------------------------------------------------------------------
    def _pose_msg(self, est: Estimate) -> PoseWithCovarianceStamped:
        msg = PoseWithCovarianceStamped()
        msg.header.stamp = to_stamp(est.stamp)
        msg.header.frame_id = self.base_frame
        pose = msg.pose.pose
        pose.position.x, pose.position.y, pose.position.z = est.x, est.y, est.z
        pose.orientation.w = math.cos(est.yaw / 2.0)
        pose.orientation.z = math.sin(est.yaw / 2.0)
        cov = np.zeros((6, 6))
        idx = [0, 1, 5]
        cov[np.ix_(idx, idx)] = est.cov
        cov[2, 2] = est.z_var
        cov[3, 3] = cov[4, 4] = TILT_VAR
        msg.pose.covariance = cov.reshape(-1).tolist()
        return msg

    def _publish_sensor(self, est: Estimate) -> None:
        self.sensor_pubs[est.source].publish(self._pose_msg(est))

    def _publish(self, est: Estimate) -> None:
        """Publish the pose, and the load goal if one is reachable (_out_lock held)."""
        msg = self._pose_msg(est)
        self.pose_pub.publish(msg)
        tf = TransformStamped(header=msg.header, child_frame_id=self.truck_frame)
        p = msg.pose.pose
        tf.transform.translation.x, tf.transform.translation.y = p.position.x, p.position.y
        tf.transform.translation.z = p.position.z
        tf.transform.rotation = p.orientation
        self.tf_pub.publish(TFMessage(transforms=[tf]))
        wall_top = est.z + self.wall_top
        goal, why = self.goal_planner.plan(est.x, est.y, est.yaw, wall_top)
        if goal is None:
            self.warn('reach', f'truck at ({est.x:.2f}, {est.y:.2f}) m: pose published, no '
                      f'load goal: {why}')
            return
        out = LoadGoal()
        out.header = msg.header
        out.goal = [float(v) for v in goal.goal]
        out.side = goal.side
        out.truck_pose = msg.pose.pose
        out.bed_height = float(wall_top)
        self.goal_pub.publish(out)

    def _publish_points(self, t: float, points: np.ndarray, rgb: np.ndarray) -> None:
        msg = PointCloud2()
        msg.header.stamp = to_stamp(t)
        msg.header.frame_id = self.base_frame
        msg.height, msg.width = 1, len(points)
        msg.fields = [PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1)
                      for i, n in enumerate(('x', 'y', 'z', 'rgb'))]
        msg.is_bigendian = False
        msg.point_step = 16
        msg.row_step = 16 * len(points)
        msg.is_dense = True
        msg.data = cloud_fields(points, np.clip(rgb, 0, 255).astype(np.uint8))
        self.points_pub.publish(msg)


def main(args=None) -> None:
    spin(lambda: [EstimatorNode()], args=args, name='truck_pose_estimator')


if __name__ == '__main__':
    main()
