"""The MuJoCo bridge's physics process: the `mujoco_sim` node and the `mujoco_lasers` node.

The two nodes share one process because the lasers must see the exact MuJoCo state of the step
they are stamped with. The physics steps in a thread of its own at a fixed 2 ms step, on sim time
that it publishes on /clock; the executor thread serves commands and services. Stereo rendering
is far heavier and runs in another process (stereo_node) from the state published here.
"""
import array
import math
import threading
import time
from typing import List, Optional

from excavator_common.diagnostics import Diagnostics
from excavator_common.health import OK, Status
from excavator_common.params import declare, length_check, Param
from excavator_common.qos import LATCHED, RELIABLE, reliable, SENSOR
from excavator_common.spin import spin
from excavator_common.timeutil import to_stamp
from excavator_interfaces.msg import Clearance, Obstacles, PayloadStatus, SoilStatus
from excavator_interfaces.srv import SetObstacles, SetTruckPose
from geometry_msgs.msg import PoseStamped
import numpy as np
import rclpy
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState, LaserScan
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from . import faults
from .scene import JOINT_NAMES, quat_to_yaw, Scene, SceneConfig, yaw_to_quat
from .sensors import LaserConfig, PlanarLaser
from .soil import SoilConfig

# [m] the pile's field spans +-this about its centre: room for 60 t at its slopes, and to spread.
PILE_HALF_SIZE = 4.5

# What a recorder takes: reliable, with a history deep enough that a subscriber that falls
# behind for a while (a recorder on a busy machine) is repaired instead of losing messages.
# With the depth 10 of before, three 3 s stalls of record_demo lost 604 of 1713 /clock messages;
# with 1000 (10 s at 100 Hz) none. Subscribers that want only the newest are not slowed by it.
RECORDED = reliable(1000)
COMMAND_TOPIC = 'effort_controller/commands'
# The render state, and the stereo process's acknowledgements (stereo_sync). Reliable, newest
# only: the sim waits for the render of the state it sent, so that state must arrive.
STATE_TOPIC = 'mujoco_sim/state'
STATE_QOS = reliable(1)
ACK_TOPIC = 'mujoco_sim/stereo_ack'
STEREO_PATIENCE_WARN = 10.0  # [s] of wall time waiting for one render before saying so


class Schedule:
    """Fires at a fixed rate of sim time, at the first step at or after each due time."""

    def __init__(self, rate_hz: float):
        self.period = 1.0 / rate_hz if rate_hz > 0 else math.inf
        self.next = 0.0

    def due(self, t: float) -> bool:
        if t + 1e-9 >= self.next:
            self.next += self.period
            if self.next <= t:  # after a reset or a stall, do not fire a burst
                self.next = t + self.period
            return True
        return False

    def restart(self) -> None:
        self.next = 0.0


class LaserNode(Node):
    """Publishes one sensor_msgs/LaserScan per laser on scan/<name>, sensor-data QoS."""

    def __init__(self, scene: Scene, names: List[str], config: LaserConfig, seed: int):
        super().__init__('mujoco_lasers')
        self.lasers = {}
        self.pubs = {}
        for i, name in enumerate(names):
            self.lasers[name] = PlanarLaser(scene.model, f'laser_{name}', config, seed=seed + i)
            if scene.soil is not None:   # the soil's height fields: marched, not mj_multiRay
                self.lasers[name].surfaces = scene.soil.ray_hits
            self.pubs[name] = self.create_publisher(LaserScan, f'scan/{name}',
                                                    SENSOR)
        self.config = config
        self.schedule = Schedule(config.rate)
        # Injected faults (faults.py), settable while running: fault_laser_<name>.
        p = declare(self, [Param(f'fault_laser_{name}', 'none', f'injected fault of laser {name}:'
                                 ' none, stop (no scans), nan or inf (every range)',
                                 check=faults.check(faults.LASER_FAULTS)) for name in names])
        self.faults = {name: p[f'fault_laser_{name}'] for name in names}
        self.add_post_set_parameters_callback(self._on_params_applied)
        # /diagnostics: the wall time a sweep of every laser takes (it holds up the physics).
        self.diag = Diagnostics(self)
        self.cast_time = self.diag.latency('cast time per sweep', warn_s=0.025, error_s=0.1)

    def _on_params_applied(self, changes) -> None:
        for change in changes:
            name = change.name[len('fault_laser_'):]
            if change.name.startswith('fault_laser_') and name in self.faults:
                self.faults[name] = str(change.value)
                self.get_logger().warning(f'laser {name}: injected fault {change.value}')

    def build(self, scene: Scene) -> list:
        """Cast every laser on the current state; return (publisher, message) pairs."""
        cfg = self.config
        began = time.monotonic()
        out = []
        for name, laser in self.lasers.items():
            msg = LaserScan()
            msg.header.stamp = to_stamp(scene.time)
            msg.header.frame_id = f'laser_{name}'
            msg.angle_min, msg.angle_max = cfg.angle_min, cfg.angle_max
            msg.angle_increment = cfg.angle_increment
            msg.time_increment = 0.0
            msg.scan_time = 1.0 / cfg.rate
            msg.range_min, msg.range_max = cfg.range_min, cfg.range_max
            scan = faults.laser_ranges(self.faults[name], laser.scan(scene.data))
            if scan is None:
                continue   # the laser went silent
            ranges = array.array('f')
            ranges.frombytes(scan.astype(np.float32).tobytes())
            msg.ranges = ranges
            out.append((self.pubs[name], msg))
        self.cast_time.add(time.monotonic() - began)
        return out


class SimNode(Node):
    """Physics: /clock, joint states, ground truth, payload; efforts in; reset, truck pose and
    obstacles."""

    def __init__(self):
        super().__init__('mujoco_sim')
        p = declare(self, [
            Param('real_time_factor', 1.0, 'sim seconds per wall second; 0 runs as fast as it '
                  'can', '', 0.0, 100.0),
            Param('n_particles', 100, 'granular payload particles', '', 0, 400, read_only=True),
            Param('particle_radius', 0.085, 'payload particle radius', 'm', 0.02, 0.2,
                  read_only=True),
            Param('particle_mass', 16.0, 'mass of one payload particle', 'kg', 0.1, 200.0,
                  read_only=True),
            Param('command_timeout', 0.2, 'sim time without an effort command before the brakes '
                  'hold the joints', 's', 0.01, 10.0),
            Param('sleep_tolerance', 0.01, 'braked, and every joint and particle slower than '
                  'this (joints: rad/s times their length scale) for 0.1 s of sim time, the site '
                  'sleeps: the physics stops stepping until a command, a truck move or a reset '
                  '(0: never sleep)', 'm/s', 0.0, 1.0, read_only=True),
            Param('start_joints', [0.0, -0.60, 1.50, 2.20], 'joint positions at reset, in joint '
                  'order', 'rad', check=length_check(4)),
            Param('truck_pose', [1.0, 6.0, 0.0], 'truck x, y [m] and yaw [rad] in base_link at '
                  'reset', '', check=length_check(3)),
            Param('truck_move_time', 1.0, 'sim time over which mujoco_sim/set_truck_pose moves '
                  'the truck (a quintic smoothstep of x, y and yaw; the load in its bed rides '
                  'along); 0: at once', 's', 0.0, 60.0),
            Param('pile_enabled', False, 'a soil pile that the bucket digs, and a truck bed that '
                  'keeps its load as a height field (soil_sim.py); needs n_particles of at least '
                  'two heaped buckets', read_only=True),
            Param('pile_xy', [9.5, -1.5], "the pile's centre in base_link at reset", 'm',
                  check=length_check(2), read_only=True),
            Param('pile_mass', 45000.0, "the pile's mass at reset (bulk density 1600 kg/m^3, "
                  'a flat top 1.8 m high, 30 deg slopes: 45 t has a foot of 3.6 m radius)', 'kg',
                  1000.0, 60000.0,
                  read_only=True),
            Param('max_obstacles', 8, 'obstacle slots for mujoco_sim/set_obstacles (upright '
                  'cylinders on mocap bodies)', '', 0, 64, read_only=True),
            Param('clock_rate', 100.0, '/clock publishing rate in sim time', 'Hz', 10.0, 500.0),
            Param('joint_state_rate', 100.0, '/joint_states rate in sim time', 'Hz', 10.0,
                  500.0),
            Param('ground_truth_rate', 10.0, '/sim/truck_pose, /sim/payload and /sim/obstacles '
                  'rate', 'Hz', 0.1, 100.0),
            Param('clearance_rate', 50.0, '/sim/clearance rate (bucket and arm to truck, machine '
                  'to obstacles, contacts)', 'Hz', 0.0, 500.0),
            Param('state_rate', 10.0, 'rate of the render state sent to the stereo process',
                  'Hz', 0.0, 100.0),
            Param('lockstep', True, 'while a controller is sending efforts, wait for its command '
                  'after each joint state, so that control sees the same delays in sim time '
                  'however fast the machine is'),
            Param('lockstep_timeout', 2.0, 'wall time to wait for a command from a controller '
                  'that is still in the graph before going on without lockstep (a controller '
                  'that stops on purpose, e.g. at an emergency stop, does not say so); one that '
                  'has left the graph is not waited for', 's', 0.001, 60.0),
            Param('stereo_sync', True, 'hold sim time until the stereo process has rendered the '
                  'last state, so that images keep their rate in sim time on a slow machine; it '
                  'is waited for as long as it is in the graph (false, also while running: '
                  'never wait)'),
            Param('enable_lasers', True, 'cast and publish the planar lasers'),
            Param('laser_names', ['upper', 'lower', 'low'], 'lasers to publish: sites '
                  'laser_<name> of the model, topics scan/<name>'),
            Param('laser_rate', 40.0, 'laser scan rate in sim time', 'Hz', 1.0, 100.0),
            Param('laser_noise_std', 0.01, 'Gaussian range noise of the lasers', 'm', 0.0, 1.0),
            Param('seed', 0, 'seed of the sensor noise', '', 0, 2**31 - 1),
            Param('frame_id', 'base_link', 'frame of the ground-truth truck pose'),
        ])
        self.scene = Scene(SceneConfig(
            n_particles=p['n_particles'], particle_radius=p['particle_radius'],
            particle_mass=p['particle_mass'], command_timeout=p['command_timeout'],
            start_joints=tuple(p['start_joints']), truck_pose=tuple(p['truck_pose']),
            sleep_tolerance=p['sleep_tolerance'], max_obstacles=p['max_obstacles'],
            truck_move_time=p['truck_move_time'],
            fill=not p['pile_enabled'],
            soil=SoilConfig(pile_xy=tuple(p['pile_xy']), pile_mass=p['pile_mass'],
                            pile_half_size=PILE_HALF_SIZE) if p['pile_enabled'] else None))
        err = self.scene.check_truck_pose(*p['truck_pose'])
        if err:
            raise ValueError(f'parameter truck_pose refused: {err}')
        self.lock = threading.Lock()
        self.rtf = p['real_time_factor']
        self.frame_id = p['frame_id']
        self.add_post_set_parameters_callback(self._on_params_applied)
        self.clock_pub = self.create_publisher(Clock, '/clock', RECORDED)
        self.joint_pub = self.create_publisher(JointState, 'joint_states', RECORDED)
        self.truck_pub = self.create_publisher(PoseStamped, 'sim/truck_pose', LATCHED)
        self.payload_pub = self.create_publisher(PayloadStatus, 'sim/payload', RECORDED)
        self.clearance_pub = self.create_publisher(Clearance, 'sim/clearance', RELIABLE)
        self.obstacles_pub = self.create_publisher(Obstacles, 'sim/obstacles', LATCHED)
        self._spills_seen = 0  # soil spill merges logged (_log_spills)
        self.soil_pub = (self.create_publisher(SoilStatus, 'sim/soil', RECORDED)
                         if self.scene.soil is not None else None)
        self.state_pub = self.create_publisher(Float64MultiArray, STATE_TOPIC, STATE_QOS)
        self.create_subscription(Float64MultiArray, COMMAND_TOPIC, self._on_command, RELIABLE)
        self.lockstep = p['lockstep']
        self.lockstep_timeout = p['lockstep_timeout']
        self._cmd_seq = 0            # valid commands received
        self._cmd_cv = threading.Condition()
        self._await_cmd = None       # _cmd_seq when the last joint state was sent
        self._lockstep_suspended = False  # after a timeout, until the next command
        self.stereo_sync = p['stereo_sync']
        self.state_period = 1.0 / p['state_rate'] if p['state_rate'] > 0 else math.inf
        self._sent_state = None      # sim time of the last state sent to the stereo process
        self._state_msg = None       # and that state, sent again while its render is awaited
        self._acked = -math.inf      # sim time of the last state it rendered
        self._sync_epoch = 0         # counts resets: a wait from before one ends
        self._ack_cv = threading.Condition()
        self.create_subscription(Float64, ACK_TOPIC, self._on_ack, RELIABLE)
        self.create_service(Trigger, 'mujoco_sim/reset', self._on_reset)
        self.create_service(SetTruckPose, 'mujoco_sim/set_truck_pose', self._on_set_truck)
        self.create_service(SetObstacles, 'mujoco_sim/set_obstacles', self._on_set_obstacles)
        self.schedules = {
            'clock': Schedule(p['clock_rate']), 'joints': Schedule(p['joint_state_rate']),
            'truth': Schedule(p['ground_truth_rate']), 'state': Schedule(p['state_rate']),
            'clearance': Schedule(p['clearance_rate'])}
        self.lasers: Optional[LaserNode] = None
        if p['enable_lasers']:
            cfg = LaserConfig(rate=p['laser_rate'], noise_std=p['laser_noise_std'])
            self.lasers = LaserNode(self.scene, list(p['laser_names']), cfg, p['seed'])
        self.steps = 0
        self._warned = {}
        # /diagnostics (this node's clock is the wall's: it makes sim time): the real-time
        # factor achieved (a figure: sim time waits for slow peers on purpose), the wall time
        # sim time waits for each stereo render, and the commands it ignored or went on
        # without.
        self.diag = Diagnostics(self)
        self.stereo_wait = self.diag.latency('stereo sync wait per render', warn_s=0.5,
                                             error_s=STEREO_PATIENCE_WARN)
        self.bad_commands = self.diag.drops('effort commands ignored', warn=1,
                                            word='ignored')
        self.lockstep_timeouts = self.diag.drops('lockstep waits timed out', warn=1,
                                                 word='timed out')
        self._rtf_mark = (time.monotonic(), 0.0)
        self.diag.add(self._pace_health)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='physics', daemon=True)
        self.get_logger().info(
            f'MuJoCo {self.scene.model.nq} qpos, {self.scene.config.n_particles} payload '
            f'particles, step {self.scene.model.opt.timestep * 1e3:.1f} ms, real-time factor '
            f'{"max" if self.rtf == 0 else self.rtf}, lasers '
            f'{list(self.lasers.lasers) if self.lasers else "off"}, '
            f'{self.scene.config.max_obstacles} obstacle slots')

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)

    def _pace_health(self, now: float) -> Status:
        """Sim seconds per wall second since the last report, against real_time_factor."""
        wall, sim = time.monotonic(), self.scene.time
        wall0, sim0 = self._rtf_mark
        self._rtf_mark = (wall, sim)
        if sim < sim0:
            return Status(OK, 'real-time factor', 'sim time was reset', {})
        achieved = (sim - sim0) / max(wall - wall0, 1e-9)
        values = {'achieved': f'{achieved:.3f}', 'asked': f'{self.rtf:g}',
                  'sim time [s]': f'{sim:.3f}'}
        asked = 'as fast as it can' if self.rtf == 0.0 else f'{self.rtf:g}'
        slow = ('; below it: the machine or a lockstep peer is slow, sim time waits, the results '
                'do not change') if self.rtf > 0.0 and achieved < 0.8 * self.rtf else ''
        return Status(OK, 'real-time factor', f'{achieved:.2f} ({asked} asked){slow}', values)

    # --- parameters that change while running ---------------------------------------------------
    def _on_params_applied(self, changes) -> None:
        """Apply values that passed the checks in params.declare."""
        for change in changes:
            if change.name == 'real_time_factor':
                self.rtf = float(change.value)
                self._pace_reset = True
            elif change.name == 'command_timeout':
                with self.lock:
                    self.scene.config.command_timeout = float(change.value)
            elif change.name == 'stereo_sync':
                with self._ack_cv:
                    self.stereo_sync = bool(change.value)
                    self._ack_cv.notify_all()
            elif change.name == 'lockstep_timeout':
                self.lockstep_timeout = float(change.value)
            elif change.name == 'truck_move_time':
                with self.lock:
                    self.scene.config.truck_move_time = float(change.value)

    # --- the physics thread ---------------------------------------------------------------------
    def _on_ack(self, msg: Float64) -> None:
        with self._ack_cv:
            self._acked = msg.data
            self._ack_cv.notify_all()

    def _wait_for_stereo(self, t: float) -> None:
        """Before the next state is due, wait until the stereo process rendered the last one.

        A lockstep wait: it lasts as long as the stereo process is in the graph (its ack
        publisher is discovered), however slow it renders, so that images keep their rate in
        sim time on any machine. It ends without the render when the process leaves the graph
        (at once when it exits; after the DDS participant lease when it is killed) or when
        stereo_sync is set false. The state goes reliably (STATE_QOS), so a render is never
        waited for that the stereo process cannot know about.
        """
        sent = self._sent_state
        if (not self.stereo_sync or sent is None
                or t + self.scene.model.opt.timestep < sent + self.state_period - 1e-9):
            return
        self._sent_state = None
        since = time.monotonic()
        try:
            self._await_render(sent, since)
        finally:
            self.stereo_wait.add(time.monotonic() - since)

    def _await_render(self, sent: float, since: float) -> None:
        resend = since
        with self._ack_cv:
            epoch = self._sync_epoch
            while (self._acked < sent - 1e-9 and self.stereo_sync and epoch == self._sync_epoch
                   and not self._stop.is_set()):
                if time.monotonic() - resend > 1.0:
                    # In case the state met the stereo process still matching: the renderer
                    # takes a state it has already rendered as done, without a render.
                    self._graph_call(self.state_pub.publish, self._state_msg)
                    resend = time.monotonic()
                if self._graph_call(self.count_publishers, ACK_TOPIC) == 0:
                    if time.monotonic() - since > 0.5:  # not a start-up race: it is gone
                        self._warn_throttled('stereo_gone', 'the stereo process has left the '
                                             f'graph; going on without the render of t = '
                                             f'{sent:.2f} s', period=10.0)
                    return
                waited = time.monotonic() - since
                if waited > STEREO_PATIENCE_WARN:
                    self._warn_throttled('stereo_slow', f'waiting {waited:.0f} s of wall time '
                                         f'for the stereo process to render t = {sent:.2f} s; '
                                         'it is still in the graph, so sim time waits (set '
                                         'stereo_sync false to go on without it)', period=10.0)
                self._ack_cv.wait(0.1)

    @staticmethod
    def _graph_call(fn, *args) -> int:
        """fn(*args) from the physics thread; 0 once rclpy is shutting down (a SIGTERM ends the
        context before this thread is stopped): the waits then end."""
        try:
            return fn(*args)
        except Exception:  # noqa: BLE001 - rclpy's RCLError once the context is invalid
            if rclpy.ok():
                raise
            return 0

    def _wait_for_command(self) -> None:
        """Lockstep: wait for the controller's answer to the joint state just sent.

        The wait ends at once when no controller is left in the graph. For one that is there it
        lasts lockstep_timeout of wall time: a controller that stops commanding on purpose (an
        emergency stop, its watchdog, a brake hold) does not say so, and only the wall clock
        tells it from a slow one. Then the physics runs free until the next command.
        """
        seen, self._await_cmd = self._await_cmd, None
        start = time.monotonic()
        with self._cmd_cv:
            while self._cmd_seq == seen and not self._stop.is_set():
                waited = time.monotonic() - start
                gone = waited > 0.05 and self._graph_call(self.count_publishers,
                                                          COMMAND_TOPIC) == 0
                if gone or waited >= self.lockstep_timeout:
                    self._lockstep_suspended = True
                    if not gone:
                        self.lockstep_timeouts.add(f'no command within '
                                                   f'{self.lockstep_timeout:.2f} s at t = '
                                                   f'{self.scene.time:.3f} s')
                        self._warn_throttled('lockstep', 'no effort command within '
                                             f'{self.lockstep_timeout:.2f} s of wall time after '
                                             'a joint state; running without lockstep until the '
                                             'next command')
                    return
                self._cmd_cv.wait(min(self.lockstep_timeout - waited, 0.05))

    def _run(self) -> None:
        wall0, sim0 = time.monotonic(), 0.0
        self._pace_reset = False
        while not self._stop.is_set() and rclpy.ok():
            self._wait_for_stereo(self.scene.time)
            with self.lock:
                self.scene.step(1)
                self.steps += 1
                t = self.scene.time
                out = self._due_messages(t)
            try:
                for pub, msg in out:
                    pub.publish(msg)
            except Exception:  # noqa: BLE001 - publishers go away at shutdown
                if not rclpy.ok():
                    return
                raise
            if self._await_cmd is not None:
                self._wait_for_command()
            if self._pace_reset or t < sim0:
                wall0, sim0 = time.monotonic(), t
                self._pace_reset = False
            if self.rtf > 0.0:
                ahead = (t - sim0) / self.rtf - (time.monotonic() - wall0)
                if ahead > 0.002:
                    time.sleep(ahead)
                elif ahead < -0.5:  # cannot keep up: do not try to catch up in a burst
                    wall0, sim0 = time.monotonic(), t

    def _due_messages(self, t: float) -> list:
        out = []
        s = self.schedules
        if s['clock'].due(t):
            out.append((self.clock_pub, Clock(clock=to_stamp(t))))
        if s['joints'].due(t):
            out.append((self.joint_pub, self._joint_state_msg(t)))
            # Lockstep only while commands flow: with the brakes on nobody is controlling.
            if (self.lockstep and not self._lockstep_suspended
                    and self.scene.command_age() <= self.scene.config.command_timeout):
                self._await_cmd = self._cmd_seq
        if self.lasers and self.lasers.schedule.due(t):
            out.extend(self.lasers.build(self.scene))
        if s['truth'].due(t):
            out.append((self.truck_pub, self._truck_msg(t)))
            out.append((self.payload_pub, self._payload_msg(t)))
            out.append((self.obstacles_pub, self._obstacles_msg(t)))
            if self.soil_pub is not None:
                out.append((self.soil_pub, self._soil_msg(t)))
        if s['clearance'].due(t):
            c = self.scene.clearance()
            msg = Clearance(bucket_truck=c['bucket_truck'], arm_truck=c['arm_truck'],
                            machine_truck_contacts=c['contacts'],
                            machine_obstacle=c['machine_obstacle'],
                            machine_obstacle_contacts=c['obstacle_contacts'])
            msg.header.stamp = to_stamp(t)
            msg.header.frame_id = 'world'
            out.append((self.clearance_pub, msg))
        if s['state'].due(t):
            # Only a state that the stereo process subscribes to is waited for.
            matched = self._graph_call(self.state_pub.get_subscription_count)
            self._sent_state = t if matched else None
            msg = Float64MultiArray()
            msg.data = array.array('d', self.scene.state_vector().tobytes())
            self._state_msg = msg
            out.append((self.state_pub, msg))
        return out

    def _joint_state_msg(self, t: float) -> JointState:
        q, qd, tau = self.scene.joint_state()
        msg = JointState()
        msg.header.stamp = to_stamp(t)
        msg.name = list(JOINT_NAMES)
        msg.position, msg.velocity, msg.effort = q.tolist(), qd.tolist(), tau.tolist()
        return msg

    def _truck_msg(self, t: float) -> PoseStamped:
        x, y, yaw = self.scene.truck_pose()
        msg = PoseStamped()
        msg.header.stamp = to_stamp(t)
        msg.header.frame_id = self.frame_id
        msg.pose.position.x, msg.pose.position.y = x, y
        w, _, _, z = yaw_to_quat(yaw)
        msg.pose.orientation.w, msg.pose.orientation.z = float(w), float(z)
        return msg

    def _obstacles_msg(self, t: float) -> Obstacles:
        """The placed cylinders as they are (ground truth: every height is known)."""
        o = self.scene.obstacles()
        msg = Obstacles()
        msg.header.stamp = to_stamp(t)
        msg.header.frame_id = self.frame_id
        msg.id = [int(i) for i in o['id']]
        msg.x, msg.y = o['x'].tolist(), o['y'].tolist()
        msg.radius, msg.height = o['radius'].tolist(), o['height'].tolist()
        msg.height_measured = [True] * len(msg.id)
        msg.vx, msg.vy = o['vx'].tolist(), o['vy'].tolist()
        return msg

    def _payload_msg(self, t: float) -> PayloadStatus:
        c = self.scene.payload_status()
        msg = PayloadStatus(total=c['total'], in_bucket=c['in_bucket'], in_truck=c['in_truck'],
                            spilled=c['spilled'], in_flight=c['in_flight'],
                            particle_mass=self.scene.config.particle_mass)
        msg.header.stamp = to_stamp(t)
        msg.header.frame_id = 'world'
        return msg

    def _log_spills(self) -> None:
        """One line for each particle merged as spilled since the last call: where it is."""
        soil = self.scene.soil
        seen = self._spills_seen
        if soil.spill_count < seen:  # a reset
            seen = 0
        new = soil.spill_count - seen
        if new:
            for t, x, y, z, why in list(soil.spill_events)[-min(new, len(soil.spill_events)):]:
                self.get_logger().info(
                    f'soil: {soil.particle_mass:.0f} kg spilled at t = {t:.2f} s, '
                    f'({x:.2f}, {y:.2f}, {z:.2f}) m in world, {why}')
        self._spills_seen = soil.spill_count

    def _soil_msg(self, t: float) -> SoilStatus:
        self._log_spills()
        c = self.scene.soil.status()
        msg = SoilStatus(pile_kg=c['pile'], bucket_kg=c['bucket'], truck_kg=c['truck'],
                         spilled_kg=c['spilled'], in_flight_kg=c['in_flight'],
                         total_kg=c['total'], dug_kg=self.scene.soil.cut_total,
                         truck_centre_offset_m=c['truck_centre_offset'])
        msg.header.stamp = to_stamp(t)
        msg.header.frame_id = 'world'
        return msg

    # --- inputs ---------------------------------------------------------------------------------
    def _on_command(self, msg: Float64MultiArray) -> None:
        try:
            with self.lock:
                self.scene.set_command(msg.data)
            with self._cmd_cv:
                self._cmd_seq += 1
                self._lockstep_suspended = False
                self._cmd_cv.notify_all()
        except ValueError as exc:
            self.bad_commands.add(str(exc))
            self._warn_throttled(str(exc).split(',')[0], f'effort command ignored: {exc}')

    def _warn_throttled(self, key: str, text: str, period: float = 2.0) -> None:
        """Warn at most once per `period` [s] of wall time for each kind of problem."""
        now = time.monotonic()
        if now - self._warned.get(key, -math.inf) >= period:
            self._warned[key] = now
            self.get_logger().warning(text)

    def _on_reset(self, request, response):
        with self.lock:
            self.scene.reset()
            for s in self.schedules.values():
                s.restart()
            self._sent_state = None
            with self._ack_cv:
                self._acked = -math.inf  # sim time starts again: wait for the new renders
                self._sync_epoch += 1
                self._ack_cv.notify_all()
            if self.lasers:
                self.lasers.schedule.restart()
        response.success = True
        response.message = ('machine, payload and truck are back in their starting state, no '
                            'obstacles' + (', the pile restored and the bed emptied'
                                           if self.scene.soil is not None else '') + '; t = 0')
        self.get_logger().info(response.message)
        return response

    def _on_set_obstacles(self, request, response):
        arrays = [list(request.x), list(request.y), list(request.radius), list(request.height),
                  list(request.vx), list(request.vy)]
        try:
            with self.lock:
                self.scene.set_obstacles(*arrays)
                placed = self.scene.describe_obstacles()
            response.success = True
            response.message = (f'placed {placed}' if arrays[0] else
                                'every obstacle removed')
        except ValueError as exc:
            response.success = False
            response.message = f'{exc}; nothing was changed'
        if response.success:  # rclpy refuses two severities at one call site
            self.get_logger().info(f'set_obstacles: {response.message}')
        else:
            self.get_logger().warning(f'set_obstacles refused: {response.message}')
        return response

    def _on_set_truck(self, request, response):
        pose = request.pose
        q = (pose.orientation.w, pose.orientation.x, pose.orientation.y, pose.orientation.z)
        values = (pose.position.x, pose.position.y, pose.position.z) + q
        norm = math.sqrt(sum(v * v for v in q)) if all(map(math.isfinite, q)) else math.nan
        if not all(map(math.isfinite, values)) or not norm > 1e-6:
            response.success = False
            response.message = ('the truck pose must be finite with a non-zero quaternion; '
                                f'got position {values[:3]} and quaternion {q}')
        elif abs(pose.position.z) > 1e-3:
            response.success = False
            response.message = (f'the truck stands on the ground: position.z must be 0, got '
                                f'{pose.position.z:.3f} m')
        elif math.hypot(q[1], q[2]) / norm > 1e-3:
            response.success = False
            response.message = ('the truck can only turn about z (yaw); the quaternion has roll '
                                f'or pitch: {q}')
        else:
            yaw = quat_to_yaw([v / norm for v in q])
            try:
                with self.lock:
                    response.message = self.scene.move_truck(pose.position.x, pose.position.y,
                                                             yaw)
                response.success = True
            except ValueError as exc:
                response.success = False
                response.message = str(exc)
        if response.success:  # rclpy refuses two severities at one call site
            self.get_logger().info(f'set_truck_pose: {response.message}')
        else:
            self.get_logger().warning(f'set_truck_pose refused: {response.message}')
        return response


def main(args=None) -> None:
    def make():
        node = SimNode()
        return [node, node.lasers] if node.lasers else [node]
    spin(make, args=args, name='mujoco_sim')


if __name__ == '__main__':
    main()
