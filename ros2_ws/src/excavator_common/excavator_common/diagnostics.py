"""/diagnostics for a node: its monitors (excavator_common.health) as a DiagnosticArray.

    self.diag = Diagnostics(self)                       # publishes once a second (wall time)
    scans = self.diag.rate('scan rate', expected_hz=40.0)
    ...in the scan callback: scans.tick(stamp_s(msg.header.stamp))

Each monitor becomes one diagnostic_msgs/DiagnosticStatus named '<node>: <monitor>', with the
node's name as hardware_id, and a first status '<node>' that carries the worst level. The array
is published on the absolute /diagnostics (the ROS convention: one aggregate topic) every
`period_s` of wall time, so that a stopped clock is reported too; the monitors judge rates in
the node's own time (sim time under use_sim_time).
"""
from typing import Callable, List

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from .health import DropCounter, LatencyMonitor, RateMonitor, Status, worst
from .params import Param
from .qos import reliable


def expected_rate(name: str, default: float, what: str) -> Param:
    """The parameter of an input's expected rate [Hz], for a node's declare() list."""
    return Param(name, default, f'{what} rate below which /diagnostics warns (80 %) or errs '
                 '(50 %), in sim time', 'Hz', 0.1, 1000.0)


class Diagnostics:
    """Owns a node's monitors and publishes them."""

    def __init__(self, node: Node, period_s: float = 1.0):
        self.node = node
        self._monitors: List = []
        self._extra: List[Callable[[float], Status]] = []
        self.pub = node.create_publisher(DiagnosticArray, '/diagnostics', reliable(10))
        self.timer = node.create_timer(period_s, self.publish,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))

    def rate(self, name: str, expected_hz: float, **kwargs) -> RateMonitor:
        return self._add(RateMonitor(name, expected_hz, **kwargs))

    def latency(self, name: str, warn_s: float, error_s: float, **kwargs) -> LatencyMonitor:
        return self._add(LatencyMonitor(name, warn_s, error_s, **kwargs))

    def drops(self, name: str, warn: int = 1, error: int = 0,
              word: str = 'dropped') -> DropCounter:
        return self._add(DropCounter(name, warn, error, word))

    def add(self, status_of: Callable[[float], Status]) -> None:
        """Any other check: a function of the node's time [s] that returns a Status."""
        self._extra.append(status_of)

    def _add(self, monitor):
        self._monitors.append(monitor)
        return monitor

    def statuses(self) -> List[Status]:
        now = self.node.get_clock().now().nanoseconds * 1e-9
        return [m.status(now) for m in self._monitors] + [f(now) for f in self._extra]

    def publish(self) -> None:
        statuses = self.statuses()
        name = self.node.get_fully_qualified_name().lstrip('/')
        level = worst(statuses)
        bad = [s for s in statuses if s.level == level and level != 0]
        summary = Status(level, name, '; '.join(f'{s.name}: {s.message}' for s in bad) or 'OK')
        msg = DiagnosticArray()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.status = [self._to_msg(summary, name, name)] + [
            self._to_msg(s, f'{name}: {s.name}', name) for s in statuses]
        self.pub.publish(msg)

    @staticmethod
    def _to_msg(status: Status, full_name: str, hardware_id: str) -> DiagnosticStatus:
        return DiagnosticStatus(
            level=bytes([status.level]), name=full_name, message=status.message,
            hardware_id=hardware_id,
            values=[KeyValue(key=k, value=v) for k, v in status.values.items()])
