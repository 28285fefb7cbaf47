"""Engage or release control's emergency stop from a shell or a script.

    estop on      # engage: the arm is brought to rest, commands stop, the brakes hold
    estop off     # release: the controller holds the pose the arm is in
    estop on --timeout 5

Calls control/emergency_stop (std_srvs/SetBool); prints the answer; exits 0 on success, 1 when
the service refused, 2 when it did not answer (--timeout [s] of wall time for the service to
appear, and as long again for its answer), 130 when Ctrl-C or SIGTERM ended it.
"""
import argparse
import sys
import time
from typing import Optional

from excavator_common.spin import spin
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_srvs.srv import SetBool

POLL = 0.02  # [s] of wall time between looks for the service


class EstopClient(Node):
    """Waits for the service, calls it once, and ends the spin with the exit status.

    (Not excavator_common.background_node: there a SIGTERM while waiting for the service ends
    in tracebacks; here it is one clean exit, 130, like Ctrl-C.)
    """

    def __init__(self, engage: bool, timeout: float):
        super().__init__('estop_cli')
        self.engage = engage
        self.timeout = timeout  # [s] of wall time
        self.code: Optional[int] = None
        self.client = self.create_client(SetBool, 'control/emergency_stop')
        self._future = None
        self._deadline = 0.0

    def start(self) -> None:
        """Called by excavator_common.spin before spinning."""
        self._deadline = time.monotonic() + self.timeout
        self.create_timer(POLL, self._poll, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _poll(self) -> None:
        if self.code is not None:
            return
        if self._future is None:
            if self.client.service_is_ready():
                self._future = self.client.call_async(SetBool.Request(data=self.engage))
                self._future.add_done_callback(self._answered)
                self._deadline = time.monotonic() + self.timeout
            elif time.monotonic() > self._deadline:
                print(f'estop: control/emergency_stop is not available after {self.timeout:g} s; '
                      'is scripts/start_control.sh running on this ROS_DOMAIN_ID?',
                      file=sys.stderr)
                self._end(2)
        elif time.monotonic() > self._deadline:
            print(f'estop: no answer within {self.timeout:g} s', file=sys.stderr)
            self._end(2)

    def _answered(self, future) -> None:
        answer = future.result()
        if answer is None:
            print('estop: the call ended without an answer', file=sys.stderr)
            self._end(2)
            return
        print(answer.message)
        self._end(0 if answer.success else 1)

    def _end(self, code: int) -> None:
        if self.code is None:
            self.code = code
            rclpy.try_shutdown(context=self.context)


def main(args=None) -> None:
    parser = argparse.ArgumentParser(description='engage (on) or release (off) the emergency '
                                     'stop of excavator_control')
    parser.add_argument('action', choices=['on', 'off'])
    parser.add_argument('--timeout', type=float, default=10.0,
                        help='seconds (wall time) to wait for the service [s]')
    argv = rclpy.utilities.remove_ros_args(sys.argv if args is None else args)[1:]
    opts = parser.parse_args(argv)
    if not opts.timeout > 0.0:
        parser.error('--timeout must be > 0 s')
    nodes = []

    def make_nodes():
        nodes.append(EstopClient(opts.action == 'on', opts.timeout))
        return nodes

    spin(make_nodes, args=args, name='estop')
    sys.exit(nodes[0].code if nodes and nodes[0].code is not None else 130)


if __name__ == '__main__':
    main()
