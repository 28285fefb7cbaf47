"""The one main loop (STYLE.md 2): spin nodes on one executor, then end them cleanly.

    def main(args=None):
        spin(lambda: [MyNode()], args=args, name='my_node')

`make_nodes` is called after rclpy.init and returns the nodes (the first may create the others).
They share one SingleThreadedExecutor. Before the spin, each node's `start()` (if it has one)
runs. Ctrl-C and SIGTERM end the spin; then each node's `stop()` (if it has one) runs, last node
first, then each `destroy_node()`, and rclpy shuts down. A
ValueError while the nodes are made (a bad parameter at start-up) is printed with the node's
name and the process exits with status 2, so that a script sees why it failed.
"""
import sys
from typing import Callable, List, Optional, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node


def spin(make_nodes: Callable[[], Sequence[Node]], args: Optional[List[str]] = None,
         name: str = 'node') -> None:
    rclpy.init(args=args)
    executor = SingleThreadedExecutor()
    nodes: List[Node] = []
    code = 0
    try:
        for node in make_nodes():
            nodes.append(node)
            executor.add_node(node)
        for node in nodes:
            start = getattr(node, 'start', None)
            if callable(start):
                start()
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as exc:
        print(f'{name}: {exc}', file=sys.stderr)
        code = 2
    except Exception:  # noqa: BLE001
        # SIGTERM shuts the context down while the executor may still wait on it.
        if rclpy.ok():
            raise
    finally:
        for node in reversed(nodes):  # every node's threads end before any node is destroyed
            stop = getattr(node, 'stop', None)
            if callable(stop):
                stop()
        for node in reversed(nodes):
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()
    if code:
        sys.exit(code)
