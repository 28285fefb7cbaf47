"""teleop: drive the machine from a terminal keyboard, through the control node.

    scripts/teleop.sh [--mode joint|task] [--scale S] [--hold S] [--rate HZ]

It sends excavator_interfaces/TeleopCommand on teleop/command (joint rates, or task rates of the
bucket pivot and pitch), stamped with sim time; the control node integrates them into its
reference within the machine's limits and tracks it (so the feed-forward, the PID, the
watchdog and the e-stop all apply). It never publishes efforts. The key map is in
teleop_keys.py (and on screen: h). The emergency-stop key calls control/emergency_stop.

While a key is held it sends at --rate Hz (wall time), then zeros for half a second after the
last key, then nothing: control's deadman (no command for 0.3 s of sim time) brings the arm to
rest and holds it, which is also what happens if this program dies. The bottom line shows the
mode, the speed scale, what is commanded, the measured joints [rad], the pivot x, y, z [m] and
the pitch q [rad] (FK of the joints), and control's state.

Needs a terminal (stdin a tty); the terminal is put back as it was on exit. It runs on sim time
unless `--ros-args -p use_sim_time:=false` says otherwise (sim_time.py).

Its main loop is not excavator_common.spin: the keyboard loop owns the main thread and the
executor spins in another, and rclpy's signal handlers are off, so that Ctrl-C and SIGTERM first
send the zero command and put the terminal back, then shut rclpy down (with rclpy's handlers
the context would be gone before the zero command could go out).
"""
import argparse
import os
import select
import shutil
import signal
import sys
import termios
import threading
import time
import tty
from typing import Optional

from excavator_common.qos import LATCHED, NEWEST, RELIABLE
from excavator_common.spin import SpinThread
from excavator_description.kinematics import ExcavatorKinematics
from excavator_interfaces.msg import ControlStatus, TeleopCommand
import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool

from .sim_time import prefer_sim_time
from .teleop_keys import HELP, KeyboardTeleop, status_line

LINGER = 0.5  # [s] of wall time of zero commands after the last key


class TeleopNode(Node):
    """Publishes the commands; keeps the newest joint state and control status."""

    def __init__(self):
        super().__init__('teleop')
        prefer_sim_time(self)  # true unless -p use_sim_time:=false
        self.kin = ExcavatorKinematics()
        self.pub = self.create_publisher(TeleopCommand, 'teleop/command', RELIABLE)
        self.create_subscription(JointState, 'joint_states', self._on_joints, NEWEST)
        self.create_subscription(ControlStatus, 'control/status', self._on_status, LATCHED)
        self.estop_client = self.create_client(SetBool, 'control/emergency_stop')
        self.lock = threading.Lock()
        self.joints: Optional[np.ndarray] = None
        self.task: Optional[np.ndarray] = None
        self.control = ''
        self.note = ''
        self._index = None

    def _on_joints(self, msg: JointState) -> None:
        try:
            if self._index is None:
                names = list(msg.name)
                self._index = [names.index(j) for j in self.kin.joint_names]
            q = np.array([msg.position[i] for i in self._index])
            task = self.kin.fk(q)
            with self.lock:
                self.joints, self.task = q, task
        except (ValueError, IndexError):
            self.note = f'joint_states without the joints {list(self.kin.joint_names)}'

    def _on_status(self, msg: ControlStatus) -> None:
        self.control = msg.state

    def send(self, mode: str, velocity: np.ndarray) -> None:
        msg = TeleopCommand()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = 'base_link'
        msg.mode = mode
        msg.velocity = np.asarray(velocity, dtype=float)
        self.pub.publish(msg)

    def estop(self, engage: bool) -> None:
        """Call control/emergency_stop; the answer shows up in the status line."""
        if not self.estop_client.service_is_ready():
            self.note = ('control/emergency_stop is not available: is scripts/start_control.sh '
                         'running on this ROS_DOMAIN_ID?')
            return
        future = self.estop_client.call_async(SetBool.Request(data=engage))
        self.note = 'emergency stop: engaging...' if engage else 'emergency stop: releasing...'

        def done(fut) -> None:
            answer = fut.result()
            self.note = answer.message if answer is not None else 'no answer from control'
        future.add_done_callback(done)

    def pose(self):
        with self.lock:
            return self.joints, self.task


def _read_keys(fd: int, timeout: float) -> str:
    ready, _, _ = select.select([fd], [], [], timeout)
    if not ready:
        return ''
    data = os.read(fd, 64)
    if not data:
        raise EOFError('the terminal closed')
    text = data.decode('utf-8', errors='ignore')
    # Escape sequences (arrows, function keys) mean nothing here: drop them whole.
    out, i = [], 0
    while i < len(text):
        if text[i] == '\x1b':
            i += 1
            if i < len(text) and text[i] in '[O':
                i += 1
                while i < len(text) and not text[i].isalpha() and text[i] != '~':
                    i += 1
            i += 1
            continue
        out.append(text[i])
        i += 1
    return ''.join(out)


def run(node: TeleopNode, keys: KeyboardTeleop, rate: float) -> None:
    fd = sys.stdin.fileno()
    out = sys.stdout
    out.write(HELP.replace('\n', '\r\n') + '\r\n\r\n')
    out.flush()
    period = 1.0 / rate
    next_send = 0.0
    next_draw = 0.0
    last_active = -1e9
    while True:
        now = time.monotonic()
        for key in _read_keys(fd, min(period, 0.05)):
            now = time.monotonic()
            action = keys.handle(key, now)
            if action == 'quit':
                node.send(keys.mode, np.zeros(4))
                return
            if action == 'estop':
                node.send(keys.mode, np.zeros(4))
                node.estop(True)
            elif action == 'release':
                node.estop(False)
            elif action == 'help':
                out.write('\r\x1b[K' + HELP.replace('\n', '\r\n') + '\r\n')
            if key in ' m':
                next_send = 0.0   # a stop goes out at once
        now = time.monotonic()
        if keys.moving(now):
            last_active = now
        if now >= next_send and now - last_active <= LINGER:
            node.send(keys.mode, keys.velocity(now))
            next_send = now + period
        if now >= next_draw:
            joints, task = node.pose()
            width = shutil.get_terminal_size((160, 24)).columns
            out.write('\r\x1b[K' + status_line(keys, now, joints, task, node.control,
                                               node.note, width - 1))
            out.flush()
            next_draw = now + 0.1


def _interrupt(*_) -> None:
    raise KeyboardInterrupt


def main(args=None) -> None:
    argv = rclpy.utilities.remove_ros_args(sys.argv if args is None else args)[1:]
    parser = argparse.ArgumentParser(prog='teleop', description='Keyboard teleoperation '
                                     'through the control node (teleop/command).')
    parser.add_argument('--mode', choices=['joint', 'task'], default='joint',
                        help='the mode at start (m switches)')
    parser.add_argument('--scale', type=float, default=0.3,
                        help='the speed scale at start, 0.1 to 1')
    parser.add_argument('--hold', type=float, default=0.6,
                        help='[s] a key drives its axis this long after its last press or '
                        'repeat (longer than the terminal auto-repeat delay)')
    parser.add_argument('--rate', type=float, default=20.0,
                        help='[Hz] of wall time: command rate while keys are held')
    opts = parser.parse_args(argv)
    try:
        keys = KeyboardTeleop(opts.mode, opts.scale, opts.hold)
    except ValueError as exc:
        parser.error(str(exc))
    if not 1.0 <= opts.rate <= 100.0:
        parser.error('--rate must be within [1, 100] Hz')
    if not sys.stdin.isatty():
        print('teleop: stdin is not a terminal; run scripts/teleop.sh in a terminal (or a '
              'tmux pane)', file=sys.stderr)
        sys.exit(2)
    # Ctrl-C (also a key here) and SIGTERM end the loop as KeyboardInterrupt, so that the zero
    # command goes out and the terminal is put back; rclpy's handlers would shut it down first.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGTERM, _interrupt)
    node = TeleopNode()
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = SpinThread(executor, 'teleop_spin')
    fd = sys.stdin.fileno()
    saved = termios.tcgetattr(fd)
    code = 0
    try:
        tty.setcbreak(fd)
        run(node, keys, opts.rate)
    except (KeyboardInterrupt, ExternalShutdownException):
        node.send(keys.mode, np.zeros(4))
    except EOFError:
        code = 1
    finally:
        termios.tcsetattr(fd, termios.TCSADRAIN, saved)
        sys.stdout.write('\r\n')
        sys.stdout.flush()
        time.sleep(0.1)  # let the last zero command go out
        spinner.stop()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    sys.exit(code)


if __name__ == '__main__':
    main()
