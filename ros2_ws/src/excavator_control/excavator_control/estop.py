"""Engage or release control's emergency stop from a shell or a script.

    estop on      # engage: the arm is brought to rest, commands stop, the brakes hold
    estop off     # release: the controller holds the pose the arm is in
    estop on --timeout 5

Calls control/emergency_stop (std_srvs/SetBool); prints the answer; exits 0 on success, 1 when
the service refused, 2 when it did not answer.
"""
import argparse
import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from std_srvs.srv import SetBool


def main(args=None) -> None:
    parser = argparse.ArgumentParser(description='engage (on) or release (off) the emergency '
                                     'stop of excavator_control')
    parser.add_argument('action', choices=['on', 'off'])
    parser.add_argument('--timeout', type=float, default=10.0,
                        help='seconds (wall time) to wait for the service [s]')
    argv = rclpy.utilities.remove_ros_args(sys.argv if args is None else args)[1:]
    opts = parser.parse_args(argv)
    rclpy.init(args=args)
    node = Node('estop_cli')
    code = 2
    try:
        client = node.create_client(SetBool, 'control/emergency_stop')
        if not client.wait_for_service(timeout_sec=opts.timeout):
            print(f'estop: control/emergency_stop is not available after {opts.timeout:g} s; is '
                  'scripts/start_control.sh running on this ROS_DOMAIN_ID?', file=sys.stderr)
        else:
            future = client.call_async(SetBool.Request(data=opts.action == 'on'))
            rclpy.spin_until_future_complete(node, future, timeout_sec=opts.timeout)
            answer = future.result()
            if answer is None:
                print(f'estop: no answer within {opts.timeout:g} s', file=sys.stderr)
            else:
                print(answer.message)
                code = 0 if answer.success else 1
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 130
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    sys.exit(code)


if __name__ == '__main__':
    main()
