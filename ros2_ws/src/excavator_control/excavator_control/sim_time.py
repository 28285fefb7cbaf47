"""use_sim_time for the command-line tools that have no YAML (teleop, scripted_operator).

They run on sim time by default, like every node of the stack, but the command line decides:

    teleop --ros-args -p use_sim_time:=false     # wall time: the clock of a real machine

Forcing it with Node(parameter_overrides=[...]) would win over the command line (rclpy lays the
constructor's overrides over the global arguments), so the value is set after the node is made,
and only when neither a `-p` nor a parameter file gave one.
"""
from rclpy.node import Node
from rclpy.parameter import Parameter

NAME = 'use_sim_time'


def given_on_command_line(node: Node, name: str) -> bool:
    """True when the ROS arguments (-p, --params-file) gave this node a value for name.

    rclpy's Node keeps what the global arguments and parameter files give it, matched to its
    name (wildcards included), in `_parameter_overrides` (a protected attribute, there from
    Dashing to Rolling); no public call returns it.
    """
    return name in getattr(node, '_parameter_overrides', {})


def prefer_sim_time(node: Node) -> bool:
    """Set use_sim_time true unless the command line set it; return the value in force."""
    if not given_on_command_line(node, NAME):
        node.set_parameters([Parameter(NAME, value=True)])
    return bool(node.get_parameter(NAME).value)
