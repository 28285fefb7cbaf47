"""In-process rclpy tests: actions work with the wheels, and the node refuses bad goals.

The first test is the small action that confirms rclpy actions (rcl_action, action_msgs,
unique_identifier_msgs from the pip wheels) work: a server and a client in one process, with
feedback, a result and a cancel. Everything runs in a namespace of this process's own, so that
nothing here can reach a graph that runs beside it (the node's planner and control clients find
no servers there). The whole load over the real graph is tests/test_action_graph.py.
"""
import os
import time

from action_msgs.msg import GoalStatus
from excavator_common.spin import in_executor, SpinThread
from excavator_interfaces.action import LoadTruck
from excavator_task import load_truck_node
from excavator_task.load_truck_node import LoadTruckNode
import pytest
import rclpy
from rclpy.action import ActionClient, ActionServer, CancelResponse
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.task import Future

NS = f'/load_truck_test_{os.getpid()}'
WALL = 20.0  # [s] bound on each wait (these tests use no sim time)


@pytest.fixture()
def ros():
    rclpy.init(args=['test', '--ros-args', '-r', f'__ns:={NS}'])
    executor = SingleThreadedExecutor()
    nodes = []

    def add(node):
        nodes.append(node)
        executor.add_node(node)
        return node
    spinner = SpinThread(executor, 'load_truck_test_spin')
    yield add
    spinner.stop()
    executor.shutdown()
    for node in nodes:
        node.destroy_node()
    rclpy.try_shutdown()


def wait(future, what: str):
    deadline = time.monotonic() + WALL
    while not future.done() and time.monotonic() < deadline:
        time.sleep(0.01)
    assert future.done(), f'no {what} within {WALL} s'
    return future.result()


def test_rclpy_actions_work_with_the_wheels(ros):
    """A small server: feedback per step, a result, and a cancel that it honours."""
    server_node = ros(Node('tiny_server'))
    release = {}

    async def execute(handle):
        for step in range(3):
            handle.publish_feedback(LoadTruck.Feedback(phase=step, text=f'step {step}'))
        if handle.request.passes == 2:  # wait until canceled
            release['go'] = Future()
            await release['go']
            handle.canceled()
            return LoadTruck.Result(success=False, message='canceled')
        handle.succeed()
        return LoadTruck.Result(success=True, passes=handle.request.passes, message='done')

    def cancel(handle):
        if 'go' in release:
            release['go'].set_result(True)
        return CancelResponse.ACCEPT
    ActionServer(server_node, LoadTruck, 'tiny', execute_callback=execute,
                 cancel_callback=cancel)
    client_node = ros(Node('tiny_client'))
    client = ActionClient(client_node, LoadTruck, 'tiny')
    assert client.wait_for_server(timeout_sec=WALL)
    feedback = []
    # From the executor's thread (in_executor): from here rclpy's client may drop the answer.
    handle = wait(in_executor(client_node, client.send_goal_async, LoadTruck.Goal(passes=1),
                              feedback_callback=feedback.append), 'answer')
    assert handle.accepted
    # The feedback before the result is asked for: rclpy's client forgets a goal's feedback
    # callback once it has the result, and feedback and result travel apart.
    deadline = time.monotonic() + WALL
    while len(feedback) < 3 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert [f.feedback.text for f in feedback] == ['step 0', 'step 1', 'step 2']
    res = wait(in_executor(client_node, handle.get_result_async), 'result')
    assert res.status == GoalStatus.STATUS_SUCCEEDED and res.result.passes == 1
    # Cancel.
    handle = wait(in_executor(client_node, client.send_goal_async, LoadTruck.Goal(passes=2)),
                  'answer')
    deadline = time.monotonic() + WALL
    while 'go' not in release and time.monotonic() < deadline:
        time.sleep(0.01)
    wait(in_executor(client_node, handle.cancel_goal_async), 'cancel answer')
    res = wait(in_executor(client_node, handle.get_result_async), 'result')
    assert res.status == GoalStatus.STATUS_CANCELED and res.result.message == 'canceled'


@pytest.mark.parametrize('goal, code, words', [
    (LoadTruck.Goal(passes=0, target_mass_kg=0.0), LoadTruck.Result.ERROR_INVALID_GOAL,
     'give passes > 0, or target_mass_kg > 0'),
    (LoadTruck.Goal(passes=21), LoadTruck.Result.ERROR_INVALID_GOAL, 'at most max_passes 20'),
    (LoadTruck.Goal(passes=1, primitive='load_up'), LoadTruck.Result.ERROR_INVALID_GOAL,
     'the planner is not available'),
])
def test_the_node_refuses_bad_goals_with_a_reason(ros, goal, code, words, monkeypatch):
    # No planner runs here: waiting the whole discovery time for it would only slow the test.
    monkeypatch.setattr(load_truck_node, 'DISCOVERY_WAIT', 0.5)
    ros(LoadTruckNode())
    node = ros(Node('client'))
    client = ActionClient(node, LoadTruck, 'excavator/load_truck')
    assert client.wait_for_server(timeout_sec=WALL)
    handle = wait(in_executor(node, client.send_goal_async, goal), 'answer')
    res = wait(in_executor(node, handle.get_result_async), 'result')
    assert res.status == GoalStatus.STATUS_ABORTED
    assert not res.result.success and res.result.error_code == code
    assert res.result.message.startswith('goal refused, nothing moved: ')
    assert words in res.result.message


def test_a_goal_without_a_graph_waits_for_perception_and_cancels(ros):
    """Nothing perceived: the goal waits in `perceive`; a cancel asks control/stop, which is not
    there: the result says so, and how to stop the arm instead."""
    ros(LoadTruckNode())
    node = ros(Node('client'))
    client = ActionClient(node, LoadTruck, 'excavator/load_truck')
    assert client.wait_for_server(timeout_sec=WALL)
    feedback = []
    handle = wait(in_executor(node, client.send_goal_async, LoadTruck.Goal(target_mass_kg=2000.0),
                              feedback_callback=feedback.append), 'answer')
    deadline = time.monotonic() + WALL
    while not feedback and time.monotonic() < deadline:
        time.sleep(0.01)
    fb = feedback[0].feedback
    assert fb.phase == LoadTruck.Feedback.PHASE_PERCEIVE and fb.phase_name == 'perceive'
    assert fb.passes_goal == 2 and fb.pass_number == 1  # 2000 kg at 1600 kg a bucket
    wait(in_executor(node, handle.cancel_goal_async), 'cancel answer')
    res = wait(in_executor(node, handle.get_result_async), 'result')
    assert res.status == GoalStatus.STATUS_CANCELED
    assert res.result.error_code == LoadTruck.Result.ERROR_CANCELED
    assert 'the stop failed: the service control/stop is not available' in res.result.message
