"""dofbot_driver on simulated servo buses that take a real I2C bus's time: it reports what the bus carries."""

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import QoSProfile, ReliabilityPolicy

from node_support import Observed

RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


class BusReports(Observed):
    def __init__(self, node):
        super().__init__()
        self.reports = []
        node.create_subscription(DiagnosticArray, "/diagnostics", self._array, RELIABLE)

    def _array(self, msg):
        for status in msg.status:
            if status.name == "dofbot_driver: bus":
                with self.lock:
                    self.reports.append({value.key: value.value for value in status.values})

    def describe(self):
        return f"bus reports {self.reports}"


def test_driver_reports_the_rates_its_timed_bus_carries(ros_node, start_node):
    start_node("dofbot_driver", backend="simulated", simulated_bus_timing="i2c@100000")
    reports = BusReports(ros_node)
    # Two reports: the second covers a full second of cycles.
    reports.wait(lambda r: len(r.reports) >= 2 and float(r.reports[-1]["read_rate_hz"]) > 0, 30, "two bus reports")
    with reports.lock:
        report = reports.reports[-1]
    # The model's cycle at 100 kHz is 33.3 ms (test_hardware_bimanual_driver): it can only be slower,
    # never the 50 Hz the timer asks for.
    for rate in ("read_rate_hz", "write_rate_hz"):
        assert 0 < float(report[rate]) <= 1 / 0.0333 * 1.01, report
    assert report["retried_reads"] == report["failed_reads"] == "0"
