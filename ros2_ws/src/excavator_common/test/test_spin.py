"""in_executor: a request made from another thread runs on the executor's thread, and its
answer (or its error) reaches the caller; a node in no executor is refused with a reason.
background_node: a signal ends a client that waits on it."""
import os
import signal
import subprocess
import sys
import threading
import time

from excavator_common.spin import in_executor, SpinThread
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.task import Future

WALL = 20.0  # [s] bound on each wait (no sim time here)


@pytest.fixture()
def spinning():
    context = Context()
    rclpy.init(context=context)
    node = Node('in_executor_test', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    spinner = SpinThread(executor, 'in_executor_test_spin')
    yield node, spinner.thread
    spinner.stop()
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def _wait(future: Future) -> None:
    deadline = time.monotonic() + WALL
    while not future.done() and time.monotonic() < deadline:
        time.sleep(0.01)
    assert future.done(), f'not done within {WALL} s'


def test_the_request_runs_on_the_executor_thread_and_its_answer_comes_back(spinning):
    node, thread = spinning
    seen = {}

    def request(value):
        # What an action client's *_async does: hand back a future that completes later. The
        # caller's thread must not be the one that sends.
        seen['thread'] = threading.current_thread()
        answer = Future()
        node.executor.create_task(lambda: answer.set_result(value * 2))
        return answer
    got = in_executor(node, request, 21)
    _wait(got)
    assert got.result() == 42
    assert seen['thread'] is thread


def test_errors_reach_the_caller(spinning):
    node, _ = spinning

    def broken():
        raise ValueError('no server')
    got = in_executor(node, broken)
    _wait(got)
    assert isinstance(got.exception(), ValueError) and 'no server' in str(got.exception())


def test_a_node_in_no_executor_is_refused():
    context = Context()
    rclpy.init(context=context)
    node = Node('alone', context=context)
    try:
        with pytest.raises(RuntimeError, match='in no executor'):
            in_executor(node, lambda: None)
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_a_shutdown_that_races_the_wait_still_ends_the_spin():
    """A signal can shut the context down between SpinThread's check and the wait in spin_once,
    which then raises RCLError ('context is not valid'; a CI run's thread died of it and its
    client waited on): on_shutdown is still called."""
    from rclpy._rclpy_pybind11 import RCLError
    context = Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)

    def racing_spin_once(timeout_sec=None):
        context.shutdown()                      # the signal handler, between check and wait
        raise RCLError('context is not valid, either rcl_init() was not called or '
                       'rcl_shutdown() was called.')
    executor.spin_once = racing_spin_once
    ended = threading.Event()
    spinner = SpinThread(executor, 'race_test_spin', on_shutdown=ended.set)
    try:
        assert ended.wait(WALL), 'on_shutdown was not called'
    finally:
        spinner.stop()
        executor.shutdown()
        rclpy.try_shutdown(context=context)


CLIENT = '''
import sys, time
from excavator_common.spin import background_node
with background_node('signal_test'):
    try:
        print('ready', flush=True)
        while True:          # a client waiting on what its node hears
            time.sleep(0.01)
    except KeyboardInterrupt:
        print('interrupted', flush=True)
        sys.exit(3)
'''


@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGINT])
def test_a_signal_ends_a_client_that_waits_on_its_background_node(sig, tmp_path):
    """rclpy's handlers shut the context down on Ctrl-C or SIGTERM; the main thread, which would
    wait on, is interrupted (seen: evaluate waited on after SIGTERM)."""
    env = dict(os.environ, ROS_DOMAIN_ID='0', ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    proc = subprocess.Popen([sys.executable, '-c', CLIENT], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=env)
    try:
        assert proc.stdout.readline().strip() == 'ready'
        proc.send_signal(sig)
        out, _ = proc.communicate(timeout=WALL)
    finally:
        proc.kill()
    assert proc.returncode == 3 and 'interrupted' in out, (proc.returncode, out)
