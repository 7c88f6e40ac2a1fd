"""Node health on /diagnostics (diagnostic_msgs/DiagnosticArray), where rqt_robot_monitor and
diagnostic_aggregator look, and log lines throttled per reason.

A node keeps one status per component (itself, each arm it drives), each named `node: component`
with a hardware_id. A status goes out as soon as its level or message changes, and all of them
once a second: values (counters, positions) refresh at that rate, not at the rate they change.
"""

from __future__ import annotations

import math
import time
from typing import Callable, Mapping

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.impl.rcutils_logger import RcutilsLogger
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

DIAGNOSTICS_TOPIC = "/diagnostics"
PERIOD_S = 1.0
# As diagnostic_updater publishes: reliable, a short history, not latched (the 1 Hz repeat serves late joiners).
_DIAGNOSTICS_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)


class Diagnostics:
    """One node's statuses on /diagnostics: on a change of level or message, and all at 1 Hz."""

    def __init__(self, node: Node, hardware_id: str, refresh: Callable[[], None] | None = None) -> None:
        self._node = node
        self.hardware_id = hardware_id  # of the node's own status; a component's may differ (an arm's bus)
        self._refresh = refresh  # reports what only the 1 Hz tick needs (positions, counts), before it goes out
        self._publisher = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, _DIAGNOSTICS_QOS)
        self._statuses: dict[str, DiagnosticStatus] = {}
        node.create_timer(PERIOD_S, self.publish_all)

    def report(self, level: bytes, message: str, values: Mapping[str, object] | None = None,
               component: str = "", hardware_id: str = "") -> None:
        """Set the node's status (or a component's: e.g. "left arm"), publishing it if it changed."""
        name = f"{self._node.get_name()}: {component}" if component else self._node.get_name()
        status = DiagnosticStatus(
            level=level, name=name, message=message, hardware_id=hardware_id or self.hardware_id,
            values=[KeyValue(key=key, value=_text(value)) for key, value in (values or {}).items()])
        previous = self._statuses.get(name)
        self._statuses[name] = status
        if previous is None or (previous.level, previous.message) != (level, message):
            self._publish([status])

    def publish_all(self) -> None:
        if self._refresh is not None:
            self._refresh()
        if self._statuses:
            self._publish(list(self._statuses.values()))

    def _publish(self, statuses: list[DiagnosticStatus]) -> None:
        array = DiagnosticArray(status=statuses)
        array.header.stamp = self._node.get_clock().now().to_msg()
        self._publisher.publish(array)


class ReasonThrottle:
    """Log lines at most once per period for each reason: a frequent reason cannot hide a rarer one."""

    def __init__(self, logger: RcutilsLogger, period_s: float = 2.0) -> None:
        self._logger = logger
        self.period_s = period_s
        self._last_logged: dict[str, float] = {}

    def warn(self, reason: str, message: str) -> None:
        if self._due(reason):
            self._logger.warn(message)

    def error(self, reason: str, message: str) -> None:
        if self._due(reason):
            self._logger.error(message)

    def _due(self, reason: str) -> bool:
        now = time.monotonic()
        if now - self._last_logged.get(reason, -math.inf) < self.period_s:
            return False
        self._last_logged[reason] = now
        return True


def _text(value: object) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)
