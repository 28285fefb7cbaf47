"""In-process rclpy tests of the control nodes' parameters and of use_sim_time.

The defaults come from the installed control.yaml, so a node started without --params-file
has the shipped values; use_sim_time comes from the YAML (or the tools' own default) and a
`-p use_sim_time:=false` on the command line always wins. No graph: nothing is spun.
"""
from excavator_control.control_node import JointControllerNode, TrajectoryFollowerNode
from excavator_control.defaults import config_path, Defaults
from excavator_control.sim_time import prefer_sim_time
import pytest
import rclpy
from rclpy.node import Node


def _nodes(args):
    rclpy.init(args=['control_node', '--ros-args', *args])
    controller = JointControllerNode()
    return controller, TrajectoryFollowerNode(controller)


def _end(nodes):
    for node in reversed(nodes):
        getattr(node, 'stop', lambda: None)()
        node.destroy_node()
    rclpy.try_shutdown()


def test_without_the_yaml_the_nodes_have_its_values():
    nodes = _nodes([])
    try:
        for node in nodes:
            shipped = Defaults(node.get_name()).values
            assert shipped, node.get_name()
            for name, value in shipped.items():
                got = node.get_parameter(name).value
                got = list(got) if isinstance(value, list) else got
                assert got == value, f'{node.get_name()}.{name}'
            assert node.get_parameter('use_sim_time').value is False  # not forced in code
        # ... and what they run with.
        d = Defaults('joint_controller')
        sup = nodes[0].supervisor
        assert sup.config.watchdog_timeout == d.number('watchdog_timeout')
        assert list(sup.control.pid.gains.kp) == d.numbers('kp', 4)
        assert list(sup.teleop.config.accel_limit) == d.numbers('teleop_accel_limit', 4)
        f = Defaults('trajectory_follower')
        assert nodes[1].config.start_tolerance == f.number('start_tolerance')
    finally:
        _end(nodes)


@pytest.mark.parametrize('extra, expected', [([], True), (['-p', 'use_sim_time:=false'], False)])
def test_use_sim_time_from_the_yaml_and_the_command_line_wins(extra, expected):
    nodes = _nodes(['--params-file', str(config_path()), *extra])
    try:
        for node in nodes:
            assert node.get_parameter('use_sim_time').value is expected, node.get_name()
    finally:
        _end(nodes)


@pytest.mark.parametrize('args, expected', [
    ([], True),
    (['-p', 'use_sim_time:=false'], False),
    (['-p', 'probe:use_sim_time:=false'], False),
    (['-p', 'other:use_sim_time:=false'], True),
    (['-p', 'use_sim_time:=true'], True),
    (['--params-file', 'FILE'], False),
])
def test_the_tools_run_on_sim_time_unless_told_otherwise(tmp_path, args, expected):
    params = tmp_path / 'p.yaml'
    params.write_text('/**:\n  ros__parameters:\n    use_sim_time: false\n')
    args = [str(params) if a == 'FILE' else a for a in args]
    context = rclpy.Context()
    rclpy.init(args=['tool', '--ros-args', *args], context=context)
    try:
        node = Node('probe', context=context)
        assert prefer_sim_time(node) is expected
        assert node.get_parameter('use_sim_time').value is expected
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
