"""scripted_operator: a deterministic stand-in for a person, loading a truck through teleop.

    scripted_operator --side left|right [--task load|return|approach|dig] [--pile X Y]
                      [--seed N] [--wait-marker] [--wait-subscribers N] [--settle S]
                      [--hold S] [--timeout S]

It drives the same interface a person at scripts/teleop.sh does: TeleopCommand messages on
teleop/command (task-space rates), which the control node integrates into its reference. The
decisions are operator_profile.OperatorProfile's (--task load: lift, swing over the bed and
dump; --task return: from where the load ended, swing back to the dig pose, closing the bucket
and lowering it once clear of the truck), made on each joint state from the FK of the
measured joints, and stamped with that joint state's sim time; nothing depends on the wall
clock, so a seed gives the same operator every run. --task approach and --task dig are
dig_profile.DigProfile's (to the entry above the pile's face at --pile; the dig into it, the
drag, the curl and the lift to the load's start).

Start-up: it waits for joint states, for control to hold the arm (control/status) and for
--wait-subscribers subscribers of teleop/command (control, and a recorder that is to record
every command: record_demo subscribes to a topic within a second of its first publisher), and
with --wait-marker for the recorder's 'start' on /demo/marker (scripts/record_demo.sh started
after this), then keeps the arm at rest for --settle seconds of sim time before its first
move. When the dump is done
it sends zeros for --hold seconds of sim time and exits 0 (control's deadman then holds the
arm). It exits 1 if control reports an emergency stop or a watchdog, or if it is not done
within --timeout seconds of wall time; 2 on bad arguments; 130 when Ctrl-C or SIGTERM ends it.
It runs on sim time unless `--ros-args -p use_sim_time:=false` says otherwise (sim_time.py).
"""
import argparse
import sys
from typing import Optional

from excavator_common.qos import LATCHED, NEWEST, RELIABLE
from excavator_common.spin import spin
from excavator_common.timeutil import stamp_s
from excavator_description.kinematics import ExcavatorKinematics
from excavator_interfaces.msg import ControlStatus, TeleopCommand
import numpy as np
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from .dig_profile import DIG_TASKS, DigProfile
from .operator_profile import OperatorProfile
from .sim_time import prefer_sim_time

MARKER_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
READY_STATES = (ControlStatus.HOLDING, ControlStatus.DONE, ControlStatus.REJECTED,
                ControlStatus.TELEOP, ControlStatus.STOPPED)


class ScriptedOperator(Node):
    """Sends the profile's TeleopCommands, one per joint state, until the dump is done."""

    def __init__(self, side: str, seed: int, wait_marker: bool, settle: float, hold: float,
                 subscribers: int = 1, task: str = 'load', timeout: float = 180.0,
                 pile_xy=(9.5, -1.5)):
        super().__init__('scripted_operator')
        prefer_sim_time(self)  # true unless -p use_sim_time:=false
        self.timeout = timeout  # [s] of wall time
        self.code: Optional[int] = None  # the exit status, once it is decided
        self.kin = ExcavatorKinematics()
        if task in DIG_TASKS:
            self.profile = DigProfile(pile_xy, seed, task=task)
        else:
            self.profile = OperatorProfile(side, seed, task=task)
        self.settle, self.hold = settle, hold
        self.wait_marker = wait_marker
        self.subscribers = subscribers
        self.marker_seen = not wait_marker
        self.control_state = ''
        self.control_code: Optional[int] = None  # ControlStatus's constant
        self.t0: Optional[float] = None        # [s] sim time of the profile's t = 0
        self.phase = ''
        self.finished = False
        self.failure = ''
        self.pub = self.create_publisher(TeleopCommand, 'teleop/command', RELIABLE)
        self.create_subscription(JointState, 'joint_states', self._on_joint_state, NEWEST)
        self.create_subscription(ControlStatus, 'control/status', self._on_status, LATCHED)
        if wait_marker:
            self.create_subscription(String, '/demo/marker', self._on_marker, MARKER_QOS)
        self._index = None
        p = self.profile
        if task == 'load':
            plan = (f'carry point ({p.carry_xy[0]:.2f}, {p.carry_xy[1]:.2f}, {p.carry_z:.2f}) '
                    f'm, dump to q {p.dump_q:.2f} rad')
        elif task == 'return':
            plan = (f'back to the dig pose ({p.dig_xy[0]:.2f}, {p.dig_xy[1]:.2f}, '
                    f'{p.dig_z:.2f}) m, q {p.dig_q:.2f} rad')
        else:
            plan = (f'the pile at ({pile_xy[0]:.2f}, {pile_xy[1]:.2f}) m: entry '
                    f'({p.entry[0]:.2f}, {p.entry[1]:.2f}, {p.entry[2]:.2f}) m, q '
                    f'{p.entry[3]:.2f} rad, the tip {p.depth:.2f} m under the face, a '
                    f'{p.drag:.2f} m drag')
        self.get_logger().info(
            f'scripted operator, {task}, side {side}, seed {seed}: {plan}; waiting for joint '
            'states, control' + (" and the recorder's start marker" if wait_marker else ''))

    def start(self) -> None:
        """Called by excavator_common.spin before spinning: the wall-clock deadline."""
        self.create_timer(self.timeout, self._on_timeout,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _end(self, code: int) -> None:
        """Decide the exit status and end the spin (rclpy shuts down; main exits with it)."""
        if self.code is None:
            self.code = code
            rclpy.try_shutdown(context=self.context)

    def _on_timeout(self) -> None:
        if self.code is not None:
            return
        self.get_logger().error(f'not done after {self.timeout:g} s of wall time (phase '
                                f'{self.phase or "not started"}, control '
                                f'{self.control_state or "not heard"})')
        self._end(1)

    def _on_marker(self, msg: String) -> None:
        if msg.data == 'start' and not self.marker_seen:
            self.marker_seen = True
            self.get_logger().info("the recorder's start marker is in")

    def _on_status(self, msg: ControlStatus) -> None:
        self.control_state = msg.state
        self.control_code = msg.code
        if self.t0 is not None and msg.code in (ControlStatus.ESTOP, ControlStatus.WATCHDOG) \
                and not self.failure:
            self.failure = f'control reports {msg.state}: {msg.message}'
            self.get_logger().error(f'stopping: {self.failure}')
            self._end(1)

    def _on_joint_state(self, msg: JointState) -> None:
        try:
            self._step(msg)
        except Exception as exc:  # noqa: BLE001 - say it and stop, do not drive blind
            self.failure = f'operator step failed: {exc!r}'
            self.get_logger().error(self.failure)
            self._end(1)

    def _step(self, msg: JointState) -> None:
        if self.finished or self.failure:
            return
        if self._index is None:
            names = list(msg.name)
            self._index = [names.index(j) for j in self.kin.joint_names]
        t = stamp_s(msg.header.stamp)
        q = np.array([msg.position[i] for i in self._index])
        if self.t0 is None:
            if self.marker_seen and self.control_code in READY_STATES and \
                    self.pub.get_subscription_count() >= self.subscribers:
                self.t0 = t + self.settle
                self.get_logger().info(f'ready at t = {t:.2f} s; first move after '
                                       f'{self.settle:g} s at rest')
            return
        if t < self.t0:
            return
        cmd = self.profile.command(t - self.t0, self.kin.fk(q))
        if cmd.phase != self.phase:
            self.phase = cmd.phase
            pose = self.kin.fk(q)
            self.get_logger().info(
                f'{cmd.phase} at t = {t:.2f} s: pivot ({pose[0]:.2f}, {pose[1]:.2f}, '
                f'{pose[2]:.2f}) m, q {pose[3]:.2f} rad')
        out = TeleopCommand()
        out.header.stamp = msg.header.stamp
        out.header.frame_id = 'base_link'
        out.mode = cmd.mode
        out.velocity = np.asarray(cmd.velocity, dtype=float)
        self.pub.publish(out)
        if cmd.done and t - self.t0 - self.profile.done_time >= self.hold:
            self.finished = True
            self.get_logger().info(f'done at t = {t:.2f} s')
            self._end(0)


def main(args=None) -> None:
    argv = rclpy.utilities.remove_ros_args(sys.argv if args is None else args)[1:]
    parser = argparse.ArgumentParser(
        prog='scripted_operator', description='A deterministic stand-in for a person: loads '
        'the truck through teleop/command (lift, swing, stop over the bed, dump).')
    parser.add_argument('--side', choices=['left', 'right'], default='left',
                        help="the truck's side (the simulator's default pose for that side)")
    parser.add_argument('--task', choices=['load', 'return', 'approach', 'dig'],
                        default='load',
                        help='load: from the dig pose to the dump over the bed; return: from '
                        'where the load ended back to the dig pose; approach: from the dig '
                        "pose to the entry above the pile's face; dig: from the entry into the "
                        'pile, a drag that fills the bucket, the curl and the lift to the '
                        "load's start (dig_profile.py)")
    parser.add_argument('--pile', type=float, nargs=2, default=[9.5, -1.5], metavar=('X', 'Y'),
                        help="[m] the pile's centre in base_link (approach and dig)")
    parser.add_argument('--seed', type=int, default=0, help='seed of every random choice')
    parser.add_argument('--wait-marker', action='store_true',
                        help="wait for the recorder's 'start' on /demo/marker before moving")
    parser.add_argument('--wait-subscribers', type=int, default=1, metavar='N',
                        help='wait for N subscribers of teleop/command (control is one)')
    parser.add_argument('--settle', type=float, default=1.0,
                        help='[s] of sim time at rest before the first move')
    parser.add_argument('--hold', type=float, default=3.0,
                        help='[s] of sim time of zero rates after the dump, before exiting')
    parser.add_argument('--timeout', type=float, default=180.0,
                        help='[s] of wall time before giving up')
    opts = parser.parse_args(argv)
    for name in ('settle', 'hold'):
        if not 0.0 <= getattr(opts, name) <= 60.0:
            parser.error(f'--{name} must be within [0, 60] s')
    if not 0 <= opts.wait_subscribers <= 10:
        parser.error('--wait-subscribers must be within [0, 10]')
    if not opts.timeout > 0.0:
        parser.error('--timeout must be > 0 s')
    nodes = []

    def make_nodes():
        nodes.append(ScriptedOperator(opts.side, opts.seed, opts.wait_marker, opts.settle,
                                      opts.hold, opts.wait_subscribers, opts.task, opts.timeout,
                                      tuple(opts.pile)))
        return nodes

    spin(make_nodes, args=args, name='scripted_operator')
    # No status decided: Ctrl-C or SIGTERM ended it.
    sys.exit(nodes[0].code if nodes and nodes[0].code is not None else 130)


if __name__ == '__main__':
    main()
