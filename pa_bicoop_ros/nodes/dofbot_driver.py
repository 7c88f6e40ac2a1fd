"""dofbot_driver: two DoFbots on their servo buses, every command through the safety layer.

Parameters: cell; backend (simulated | i2c | serial); left_bus / right_bus (the I2C bus number,
e.g. "1", or the serial device, e.g. "/dev/ttyUSB0"); control_rate_hz; gripper_open_rad /
gripper_closed_rad (for the toggle service); simulated_time_constant_s,
simulated_read_noise_counts, simulated_bus_timing ("none", or the bus whose time each
transaction takes: "i2c", "i2c@400000", "serial@115200") (simulated backend); topic names.
Subscribes: streamed joint commands (sensor_msgs/JointState, all twelve joints, from
trajectory_node), one JointTrajectory per arm (JointTrajectoryController topics), the e-stop
(std_msgs/Bool). Publishes /joint_states (read back from the servos every cycle), /diagnostics
(diagnostic_msgs/DiagnosticArray: the driver's status, the safety verdict's kind and reason, and
one status per arm with its bus as hardware_id, each on change and at 1 Hz) and its own status
topic (diagnostic_msgs/DiagnosticStatus: each change of the verdict's kind and reason, bus
errors; not every cycle; trajectory_node ends its motion when it says "refused"). Bad commands
are dropped, counted and logged at most every 2 s per reason. Streamed commands are drained
from their queue at the start of each cycle and judged in order. Services: ~/set_teach_mode
(SetBool), ~/toggle_left_gripper and
~/toggle_right_gripper (Trigger). The bus's achieved write and joint-state read rates and the
retried and failed reads are the "bus" status on /diagnostics (WARN when a read failed twice).

Other arms: `DofbotDriverNode(node_name, make_arms)` builds the same node over any arms with
DofbotArm's interface (command, command_joint, read_positions, set_teach_mode); sim_node drives
the MuJoCo cell this way, so the simulator accepts exactly the hardware's commands.
"""

from __future__ import annotations

from functools import partial
from typing import Callable, Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.time import Time
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory

from pa_bicoop_ros.cell import ARM_SIDES, CellConfig, load_cell
from pa_bicoop_ros.control.safety import SafetyLayer, SafetyParameters
from pa_bicoop_ros.hardware import DofbotArm, I2CBus, SerialBus, ServoBus, ServoBusError, SimulatedServoBus
from pa_bicoop_ros.hardware.bimanual_driver import BimanualDriver
from pa_bicoop_ros.hardware.bus_timing import BusTiming
from pa_bicoop_ros.kinematics.cell_model import CellKinematics
from pa_bicoop_ros.messages.joint_state import (
    JointStateError,
    arms_to_joint_state,
    cell_joint_names,
    joint_state_to_arms,
)
from pa_bicoop_ros.messages.trajectory import joint_trajectory_to_arrays
from pa_bicoop_ros.nodes.diagnostics import Diagnostics, ReasonThrottle
from pa_bicoop_ros.nodes.parameters import declare
from pa_bicoop_ros.nodes.ros_io import (
    COMMAND_QOS,
    COMMAND_STREAM_QOS,
    SENSOR_QOS,
    declare_cell_parameter,
    drain_subscription,
    run_node,
)

BACKENDS = ("simulated", "i2c", "serial")

# Builds both arms ({"left": arm, "right": arm}, each with DofbotArm's interface) for a cell.
ArmFactory = Callable[[CellConfig], dict[str, DofbotArm]]


def open_bus(backend: str, address: str, simulated_time_constant_s: float, simulated_read_noise_counts: float,
             simulated_bus_timing: str = "none") -> ServoBus:
    """One arm's servo bus; the real backends import their optional package (smbus2, pyserial) here."""
    if backend == "i2c":
        return I2CBus.open(int(address))
    if backend == "serial":
        return SerialBus.open(address)
    if backend == "simulated":
        return SimulatedServoBus(time_constant_s=simulated_time_constant_s,
                                 read_noise_counts=simulated_read_noise_counts,
                                 timing=BusTiming.parse(simulated_bus_timing))
    raise ValueError(f"parameter backend must be one of {', '.join(BACKENDS)}, got {backend!r}")


class DofbotDriverNode(Node):
    def __init__(self, node_name: str = "dofbot_driver", make_arms: ArmFactory | None = None) -> None:
        super().__init__(node_name)
        cell: CellConfig = load_cell(declare_cell_parameter(self))
        parameter = partial(declare, self)
        rate_hz = parameter("control_rate_hz", 50.0, "control cycles per second: servo reads, checks, commands",
                            minimum=1.0, maximum=500.0)
        self.gripper_positions = (
            parameter("gripper_open_rad", 0.0, "toggle service: open angle", minimum=0.0, maximum=1.5707),
            parameter("gripper_closed_rad", 1.35, "toggle service: closed angle", minimum=0.0, maximum=1.5707))
        self.cell = cell
        self.kinematics = CellKinematics(cell)
        self.arm_hardware_ids = {side: f"{side} arm of {cell.name}" for side in ARM_SIDES}
        safety = SafetyLayer(cell, self.kinematics, SafetyParameters.from_cell(cell, control_period_s=1.0 / rate_hz))
        self.driver = BimanualDriver(self._servo_arms(cell) if make_arms is None else make_arms(cell), safety)
        self.names = cell_joint_names(cell)
        self.counters = {"dropped_commands": 0, "bus_errors": 0}

        self.command_subscription = self.create_subscription(
            JointState, parameter("joint_command_topic", "/pa_bicoop/joint_commands",
                                  "streamed joint commands of both arms (subscribed)"),
            self._on_joint_command, COMMAND_STREAM_QOS)
        for side in ARM_SIDES:
            self.create_subscription(
                JointTrajectory, parameter(f"{side}_controller_topic", f"/{side}_arm_controller/joint_trajectory",
                                           f"the {side} arm's whole trajectories (subscribed)"),
                lambda msg, side=side: self._on_trajectory(side, msg), COMMAND_QOS)
            self.create_service(Trigger, f"~/toggle_{side}_gripper",
                                lambda request, response, side=side: self._on_toggle(side, response))
        self.create_subscription(Bool, parameter("estop_topic", "/pa_bicoop/estop", "e-stop: true engages"),
                                 self._on_estop, COMMAND_QOS)
        self.create_service(SetBool, "~/set_teach_mode", self._on_teach_mode)
        self.joint_state_publisher = self.create_publisher(
            JointState, parameter("joint_states_topic", "/joint_states", "joint states read back from the servos"),
            SENSOR_QOS)
        self.diagnostics_publisher = self.create_publisher(
            DiagnosticStatus, parameter("diagnostics_topic", "/pa_bicoop/driver_status",
                                        "the driver's own status: refusals, holds, bus errors"), COMMAND_QOS)
        self.diagnostics = Diagnostics(self, hardware_id=cell.name, refresh=self._report_arms)
        self.drop_log = ReasonThrottle(self.get_logger())
        self._last_summary = ""
        self._measured: np.ndarray | None = None
        self.control_timer = self.create_timer(1.0 / rate_hz, self._on_cycle)
        self._failed_reads_reported = 0

    def _servo_arms(self, cell: CellConfig) -> dict[str, DofbotArm]:
        """The real (or bus-simulated) DoFbots, on the buses the parameters name."""
        parameter = partial(declare, self)
        backend = parameter("backend", "simulated", "the servo buses", choices=BACKENDS)
        buses = {side: parameter(f"{side}_bus", default, f"the {side} arm's bus: I2C bus number or serial device")
                 for side, default in (("left", "1"), ("right", "2"))}
        simulated = (
            parameter("simulated_time_constant_s", 0.05, "simulated backend: servo response time constant",
                      minimum=0.001, maximum=10.0),
            parameter("simulated_read_noise_counts", 0.0, "simulated backend: read-back noise (servo counts)",
                      minimum=0.0, maximum=100.0),
            parameter("simulated_bus_timing", "none", "simulated backend: the bus timing model (none, i2c-100k, ...)"))
        self.arm_hardware_ids = {side: f"{side} DoFbot on {backend} bus {buses[side]}" for side in ARM_SIDES}
        return {side: DofbotArm.from_arm_config(open_bus(backend, buses[side], *simulated), cell.arms[side])
                for side in ARM_SIDES}

    def restart_driver(self) -> None:
        """A fresh driver core over the same arms: no command, no history, no latched hold position.

        For when something other than the commands moved the arms (a simulator reset)."""
        safety = self.driver.safety
        self.driver = BimanualDriver(self.driver.arms, SafetyLayer(self.cell, self.kinematics, safety.parameters))

    def ros_time(self) -> Time:
        """The driver's clock: ROS time (a subclass may run on another, e.g. the simulator's)."""
        return self.get_clock().now()

    def now_s(self) -> float:
        """The driver's clock in seconds, the clock the trajectory node stamps its commands with."""
        return self.ros_time().nanoseconds * 1e-9

    def _on_joint_command(self, msg: JointState) -> None:
        try:
            state = joint_state_to_arms(msg, self.names["left"], self.names["right"])
        except JointStateError as error:
            self._drop("joint command", error)
            return
        # The producer's stamp: the safety layer differences commands over the times they were
        # sampled; freshness is judged by when this node took the command.
        now_s = self.now_s()
        stamp_s = state.stamp_ns * 1e-9 if state.stamp_ns else now_s
        self.driver.set_joint_command(np.concatenate([state.left.position, state.right.position]), stamp_s, now_s)

    def _on_trajectory(self, side: str, msg: JointTrajectory) -> None:
        try:
            times, positions = joint_trajectory_to_arrays(msg, self.names[side])[:2]
            self.driver.follow_trajectory(side, times, positions, self.now_s())
        except ValueError as error:
            self._drop(f"{side} trajectory", error)

    def _on_estop(self, msg: Bool) -> None:
        if msg.data:
            self.driver.safety.engage_estop("e-stop topic")
        else:
            self.driver.safety.release_estop()

    def _on_teach_mode(self, request, response):
        try:
            self.driver.set_teach_mode(request.data)
            response.success, response.message = True, f"teach mode {'on' if request.data else 'off'}"
        except ServoBusError as error:
            response.success, response.message = False, str(error)
            self._bus_error(error)
        return response

    def _on_toggle(self, side: str, response):
        try:
            target = self.driver.toggle_gripper(side, *self.gripper_positions)
            response.success, response.message = True, f"{side} gripper -> {target:.3f} rad"
        except ServoBusError as error:
            response.success, response.message = False, str(error)
            self._bus_error(error)
        return response

    def _on_cycle(self) -> None:
        drain_subscription(self.command_subscription, self._on_joint_command)
        try:
            cycle = self.driver.cycle(self.now_s())
        except ServoBusError as error:
            self._bus_error(error)  # no joint state this cycle: downstream watchdogs see it age
            return
        measured = cycle.measured
        self.joint_state_publisher.publish(arms_to_joint_state(
            measured[:6], measured[6:], self.names["left"], self.names["right"], stamp=self.ros_time().to_msg()))
        self._measured = measured
        verdict = cycle.verdict
        if self.driver.teaching:
            self._report(DiagnosticStatus.OK, "teach mode")
        elif verdict.accepted:
            self._report(DiagnosticStatus.OK, "accepted")
        else:
            # Holding for want of a command is the idle state, not a problem.
            level = (DiagnosticStatus.ERROR if verdict.kind.value == "stopped" else
                     DiagnosticStatus.OK if verdict.reason.value == "no_fresh_command" else DiagnosticStatus.WARN)
            self._report(level, f"{verdict.kind.value} ({verdict.reason.value})", verdict.message)

    def _bus_error(self, error: ServoBusError) -> None:
        self.counters["bus_errors"] += 1
        self._report(DiagnosticStatus.ERROR, "bus error", str(error))

    def _drop(self, what: str, error: Exception) -> None:
        self.counters["dropped_commands"] += 1
        self.drop_log.warn(what, f"{what} dropped ({self.counters['dropped_commands']} so far): {error}")

    def _report(self, level: bytes, summary: str, detail: str = "") -> None:
        """The driver's status: published and logged when its summary (the verdict's kind and reason, not
        its figures) changes, so not every cycle; on /diagnostics its detail and counters refresh at 1 Hz."""
        self.diagnostics.report(level, summary, {"detail": detail, **self.counters})
        if summary == self._last_summary:
            return
        self._last_summary = summary
        message = f"{summary}: {detail}" if detail else summary
        if level != DiagnosticStatus.OK:
            self.get_logger().warn(message)
        self.diagnostics_publisher.publish(DiagnosticStatus(
            level=level, name=self.get_name(), message=message, hardware_id=self.cell.name,
            values=[KeyValue(key=key, value=str(value)) for key, value in self.counters.items()]))

    def _report_arms(self) -> None:
        """One status per arm, its bus the hardware_id: torque or teach mode, the positions read
        back; and the bus: what it really carries (the rates), the reads retried or failed."""
        statistics = self.driver.bus_statistics()
        failed = statistics["failed_reads"] - self._failed_reads_reported  # < 0 after restart_driver
        self._failed_reads_reported = statistics["failed_reads"]
        message = f"writes {statistics['write_rate_hz']:g} Hz, joint-state reads {statistics['read_rate_hz']:g} Hz"
        if failed > 0:
            message += f", {failed} reads failed twice"
        self.diagnostics.report(DiagnosticStatus.WARN if failed > 0 else DiagnosticStatus.OK, message, statistics,
                                component="bus")
        if self._measured is None:
            return
        mode = "teach mode" if self.driver.teaching else "torque on"
        for index, side in enumerate(ARM_SIDES):
            positions = self._measured[index * 6:(index + 1) * 6]
            self.diagnostics.report(DiagnosticStatus.OK, mode, dict(zip(self.names[side], positions.round(4))),
                                    component=f"{side} arm", hardware_id=self.arm_hardware_ids[side])


def main(args: Sequence[str] | None = None) -> None:
    run_node(DofbotDriverNode, args)


if __name__ == "__main__":
    main()
