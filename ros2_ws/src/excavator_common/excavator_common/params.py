"""Parameters that explain themselves: unit, range, and a refusal with a reason."""
from dataclasses import dataclass
import math
from typing import Any, Callable, Dict, Iterable, Optional, Sequence

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node


@dataclass
class Param:
    """One declared parameter. `unit` is shown in brackets in the description."""

    name: str
    default: Any
    description: str
    unit: str = ''
    low: Optional[float] = None
    high: Optional[float] = None
    read_only: bool = False
    check: Optional[Callable[[Any], Optional[str]]] = None  # returns a reason to refuse


def _finite(value: Any) -> bool:
    if isinstance(value, (list, tuple)):
        return all(_finite(v) for v in value)
    if isinstance(value, float):
        return math.isfinite(value)
    return True


def declare(node: Node, params: Iterable[Param]) -> Dict[str, Any]:
    """Declare the parameters with descriptors and refuse bad values with a reason.

    Returns the current values by name. Values set later pass through the same checks, and a
    refused value leaves the old one in place.
    """
    table = {p.name: p for p in params}
    for p in table.values():
        desc = ParameterDescriptor(
            description=f'{p.description}' + (f' [{p.unit}]' if p.unit else ''),
            read_only=p.read_only)
        if p.low is not None and p.high is not None and not isinstance(p.default, (list, bool)):
            if isinstance(p.default, int):
                desc.integer_range = [IntegerRange(from_value=int(p.low), to_value=int(p.high),
                                                   step=0)]
            else:
                desc.floating_point_range = [FloatingPointRange(from_value=float(p.low),
                                                                to_value=float(p.high),
                                                                step=0.0)]
        node.declare_parameter(p.name, p.default, desc)

    def reason(p: Param, value: Any) -> Optional[str]:
        if not _finite(value):
            return f'{p.name} must be finite, got {value}'
        if p.low is not None and isinstance(value, (int, float)) and not isinstance(value, bool):
            if value < p.low or value > p.high:
                return (f'{p.name} = {value} is outside [{p.low}, {p.high}]'
                        + (f' {p.unit}' if p.unit else ''))
        return p.check(value) if p.check else None

    def on_set(changes) -> SetParametersResult:
        for change in changes:
            p = table.get(change.name)
            if p is None:
                continue
            why = reason(p, change.value)
            if why:
                node.get_logger().warning(f'refused parameter: {why}')
                return SetParametersResult(successful=False, reason=why)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)
    values = {name: node.get_parameter(name).value for name in table}
    for name, value in values.items():
        why = reason(table[name], value)
        if why:
            raise ValueError(f'bad parameter at start-up: {why}')
    return values


def length_check(n: int) -> Callable[[Any], Optional[str]]:
    """A check that an array parameter has n elements."""
    def check(value: Any) -> Optional[str]:
        if len(value) != n:
            return f'expected {n} values, got {len(value)}'
        return None
    return check


def choice_check(choices: Sequence[str]) -> Callable[[Any], Optional[str]]:
    """A check that a string parameter is one of choices."""
    def check(value: Any) -> Optional[str]:
        if value not in choices:
            return f'must be one of {", ".join(choices)}; got {value!r}'
        return None
    return check
