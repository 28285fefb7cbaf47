"""The one main loop (STYLE.md 2): spin nodes on one executor, then end them cleanly.

`background_node` is the client side: a node spinning on a thread while a command calls services.
Ctrl-C or SIGTERM ends its spin and raises KeyboardInterrupt in the main thread.
`in_executor` makes an action request from another thread without losing its answer.
`SpinThread` spins an executor on a thread of its own that can be stopped before the executor is
shut down.

    def main(args=None):
        spin(lambda: [MyNode()], args=args, name='my_node')

`make_nodes` is called after rclpy.init and returns the nodes (the first may create the others).
They share one SingleThreadedExecutor. Before the spin, each node's `start()` (if it has one)
runs. Ctrl-C and SIGTERM end the spin; then each node's `stop()` (if it has one) runs, last node
first, then each `destroy_node()`, and rclpy shuts down. A
ValueError or rclpy ParameterException while the nodes are made (a bad parameter at start-up,
our check's or the descriptor's range) is printed with the node's name and the process exits
with status 2, so that a script sees why it failed.
"""
import _thread
import contextlib
import signal
import sys
import threading
from typing import Callable, Iterator, List, Optional, Sequence

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future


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
    except (ValueError, ParameterException) as exc:  # a bad parameter: say which and why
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


@contextlib.contextmanager
def background_node(name: str, use_sim_time: bool = False, args: Optional[List[str]] = None,
                    domain_id: Optional[int] = None) -> Iterator[Node]:
    """A node spinning on a thread of its own, for command-line clients and tests.

        with background_node('planner_cli') as node:
            client = node.create_client(PlanLoad, '/dmp_planner/plan_load')
            client.call(request, timeout)   # answered on the background thread

    rclpy is initialised on entry and shut down on exit. use_sim_time: the node's clock follows
    /clock (for clients that wait in sim time; they only ever run against a simulator).
    domain_id: the ROS domain; None: ROS_DOMAIN_ID from the environment.
    """
    if threading.current_thread() is threading.main_thread() and \
            signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        # A client that a script started in the background (graph_client: `cmd &`) inherits
        # SIGINT ignored, and then interrupt_main() below does nothing: a SIGTERM shut rclpy down
        # and left the main thread waiting (an evaluation's client went on after its script's
        # trap had stopped the graph). Before rclpy.init, which chains to this handler.
        signal.signal(signal.SIGINT, signal.default_int_handler)
    rclpy.init(args=args, domain_id=domain_id)
    node = rclpy.create_node(name, parameter_overrides=[
        Parameter('use_sim_time', Parameter.Type.BOOL, use_sim_time)])
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    # Ctrl-C or SIGTERM: rclpy's handlers shut the context down, and the main thread, which
    # waits on what this node hears, would wait on: interrupt it (a KeyboardInterrupt there).
    spinner = SpinThread(executor, f'{name}_spin', on_shutdown=_thread.interrupt_main)
    try:
        yield node
    finally:
        spinner.stop()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


class SpinThread:
    """executor spun on a daemon thread of its own (started at once), in spin_once steps that
    stop() ends: stop() joins the thread, so that the executor can be shut down after it. (An
    executor shut down while its thread waits in spin() can fail there: rclpy 7.1's guard
    condition gone, 'destruction was requested' or 'NoneType' object has no attribute 'handle'.)

        spinner = SpinThread(executor, 'listener_spin')
        ...
        spinner.stop()
        executor.shutdown()

    The spin also ends when the executor's context is shut down (rclpy's signal handlers);
    on_shutdown, if given, is then called on the thread (not after stop()).
    """

    def __init__(self, executor, name: str = 'spin',
                 on_shutdown: Optional[Callable[[], None]] = None):
        self.executor = executor
        self._on_shutdown = on_shutdown
        self._closing = threading.Event()
        self.thread = threading.Thread(target=self._run, name=name, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        try:
            while not self._closing.is_set() and self.executor.context.ok():
                self.executor.spin_once(timeout_sec=0.1)
        except ExternalShutdownException:
            pass
        except Exception:  # noqa: BLE001
            # A signal can shut the context down between the check above and the wait inside
            # spin_once, which then raises rclpy's RCLError ('context is not valid', seen in a
            # CI run: the thread died and the main thread waited on). That is the shutdown, not
            # a failure; anything raised while the context is still valid is one.
            if self.executor.context.ok() and not self._closing.is_set():
                raise
        finally:
            if not self._closing.is_set() and self._on_shutdown is not None:
                self._on_shutdown()

    def stop(self, timeout: float = 5.0) -> None:
        """End the spin and wait for the thread (at most timeout [s] of wall time)."""
        self._closing.set()
        self.thread.join(timeout)


def in_executor(node: Node, request: Callable[..., Future], *args, **kwargs) -> Future:
    """Call request(*args, **kwargs) on the thread of the node's executor; returns a Future of
    the result of the Future that request returned.

        sent = in_executor(node, client.send_goal_async, goal, feedback_callback=on_feedback)
        ...wait for sent.done(); handle = sent.result()

    For ActionClient.send_goal_async, get_result_async and cancel_goal_async (rclpy 7.1): they
    send first and register the answer's future after, so that an answer taken meanwhile by
    the executor's thread is dropped ('Ignoring unexpected goal response') and the future
    never completes; on a busy machine that happened. On the executor's own thread nothing is
    taken between the two.
    """
    executor = node.executor
    if executor is None:
        raise RuntimeError(f'{node.get_name()} is in no executor: nothing would answer')
    outer = Future()

    def relay(inner: Future) -> None:
        if inner.exception() is not None:
            outer.set_exception(inner.exception())
        else:
            outer.set_result(inner.result())

    def call() -> None:
        try:
            request(*args, **kwargs).add_done_callback(relay)
        except Exception as exc:  # noqa: BLE001 - handed to the caller through the future
            outer.set_exception(exc)
    executor.create_task(call)
    return outer
