"""/diagnostics under real rclpy: one status per node and per arm, each with a hardware_id, on change
and at 1 Hz; the driver's own status topic says each change once, not every control cycle (a hold
on a command growing older was a new message each cycle)."""

import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from pa_bicoop_ros.nodes.ros_io import COMMAND_QOS, SENSOR_QOS

from node_support import Observed

WATCH_S = 4.0


class Statuses(Observed):
    def __init__(self, node):
        super().__init__()
        self.arrays: list[tuple[float, list[DiagnosticStatus]]] = []
        self.driver_statuses: list[str] = []
        self.joint_state: JointState | None = None
        node.create_subscription(JointState, "/joint_states", self._joint_state, SENSOR_QOS)
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        node.create_subscription(DiagnosticArray, "/diagnostics", self._array, reliable)
        node.create_subscription(DiagnosticStatus, "/pa_bicoop/driver_status", self._driver, reliable)

    def _array(self, msg):
        with self.lock:
            self.arrays.append((time.monotonic(), list(msg.status)))

    def _joint_state(self, msg):
        with self.lock:
            self.joint_state = msg

    def _driver(self, msg):
        with self.lock:
            self.driver_statuses.append(msg.message)

    def names(self) -> set[str]:
        return {status.name for _, statuses in self.arrays for status in statuses}

    def describe(self) -> str:
        return f"names seen: {sorted(self.names())}"


def test_diagnostics_carry_each_node_and_arm_and_the_driver_does_not_flood(ros_node, start_node):
    observed = Statuses(ros_node)
    start_node("dofbot_driver", backend="simulated", control_rate_hz=100)
    start_node("trajectory_node", control_rate_hz=100)
    expected = {"dofbot_driver", "dofbot_driver: left arm", "dofbot_driver: right arm", "trajectory_node"}
    # trajectory_node reports idle once the driver's joint states reach it.
    observed.wait(lambda o: expected <= o.names() and any(
        s.name == "trajectory_node" and s.message == "idle" for _, statuses in o.arrays for s in statuses),
        60, "every node's and arm's status, trajectory_node idle")
    # One command where the arms are, then none: accepted, then a hold on an ever older command.
    commands = ros_node.create_publisher(JointState, "/pa_bicoop/joint_commands", COMMAND_QOS)
    observed.wait(lambda o: commands.get_subscription_count() > 0, 30, "the driver's command subscription")
    with observed.lock:
        start, seen = time.monotonic(), len(observed.arrays)
        driver_statuses_before = len(observed.driver_statuses)
        command = observed.joint_state
    command.header.stamp = ros_node.get_clock().now().to_msg()
    commands.publish(command)
    time.sleep(WATCH_S)
    with observed.lock:
        arrays = observed.arrays[seen:]
        driver_statuses = observed.driver_statuses[driver_statuses_before:]
        every = [status for _, statuses in observed.arrays for status in statuses]

    hardware = {status.name: status.hardware_id for status in every}
    assert hardware["dofbot_driver: left arm"] == "left DoFbot on simulated bus 1"
    assert hardware["dofbot_driver: right arm"] == "right DoFbot on simulated bus 2"
    assert hardware["dofbot_driver"] == hardware["trajectory_node"] == "dofbot_pair"
    driver = [s for s in every if s.name == "dofbot_driver"]
    assert driver[-1].level == DiagnosticStatus.OK and driver[-1].message == "hold (no_fresh_command)"
    left = [s for s in every if s.name == "dofbot_driver: left arm"][-1]
    assert left.message == "torque on" and [v.key for v in left.values][0] == "left_arm_joint1"
    # Nothing changes while the arms hold: about one array a second from each node (a loaded
    # machine may bunch two ticks), though the driver checks a held command 100 times a second.
    per_node = {name: sum(any(s.name == name for s in statuses) for _, statuses in arrays)
                for name in ("dofbot_driver", "trajectory_node")}
    assert all(1 <= count <= WATCH_S + 2 for count in per_node.values()), per_node
    # Its own topic: the changes only, though the hold's message names the command's age each cycle.
    assert driver_statuses[0] == "accepted", driver_statuses
    assert len(driver_statuses) == 2 and driver_statuses[1].startswith("hold (no_fresh_command): the newest command is")
    assert time.monotonic() - start >= WATCH_S
