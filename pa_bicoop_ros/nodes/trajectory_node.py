"""trajectory_node: keyframes -> safe, synchronised joint motion of both arms (control.keyframe_executor).

Subscribes: the keyframe (trajectory_msgs/JointTrajectory in the keyframe layout of
messages/keyframe.py), /joint_states (freshness from their header stamps), the e-stop
(std_msgs/Bool: true engages, false releases), the driver's status (a "refused" ends the motion
as refused with the driver's reason; the next one starts where the arms are measured).
Keyframes are planned in order on a planning thread of this node's own (not an executor thread)
while the control timer goes on streaming the motion in progress; the new plan takes over at a
future cycle. A plan that fails for a reason nobody foresaw refuses its keyframe, naming the error.
Publishes: joint commands for the driver at the control rate (sensor_msgs/JointState: position +
velocity of all twelve joints), with publish_controller_trajectories each arm's whole planned
trajectory on JointTrajectoryController topics when a keyframe is accepted, and its status
(diagnostic_msgs/DiagnosticStatus, latched: message = idle | moving | arrived | aborted | refused |
stopped, values: reason, keyframe_stamp_ns, and stamp_ns: this node's clock when the state began,
from which inference_node takes its next observation), published on each change only; the same state
with the drop counts on /diagnostics (diagnostic_msgs/DiagnosticArray), on change and at 1 Hz.
Dropped messages are logged at most every 2 s per reason.
"""

from __future__ import annotations

import queue
import threading
import time
import traceback
from functools import partial
from typing import Callable, Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from trajectory_msgs.msg import JointTrajectory

from pa_bicoop_ros.cell import load_cell
from pa_bicoop_ros.control.keyframe_executor import ExecutorState, ExecutorStatus, KeyframeExecutor
from pa_bicoop_ros.control.keyframe_solver import DEFAULT_MAX_PITCH_CHANGE_DEG, GripperPositions, KeyframeSolver
from pa_bicoop_ros.control.safety import SafetyLayer, SafetyParameters
from pa_bicoop_ros.control.target_projection import TargetProjection
from pa_bicoop_ros.control.trajectory import CellTrajectoryPlanner
from pa_bicoop_ros.kinematics.cell_model import CellKinematics
from pa_bicoop_ros.messages.joint_state import (
    JointStateError,
    arms_to_joint_state,
    cell_joint_names,
    joint_state_to_arms,
)
from pa_bicoop_ros.messages.keyframe import KeyframeMessageError, keyframe_from_message
from pa_bicoop_ros.messages.trajectory import arm_joint_trajectories
from pa_bicoop_ros.nodes.diagnostics import Diagnostics, ReasonThrottle
from pa_bicoop_ros.nodes.parameters import declare
from pa_bicoop_ros.nodes.ros_io import (
    COMMAND_QOS,
    COMMAND_STREAM_QOS,
    LATCHED_QOS,
    SENSOR_QOS,
    declare_cell_parameter,
    run_node,
)

_PLAN_ATTEMPTS = 5

_STATUS_LEVEL = {
    ExecutorState.IDLE: DiagnosticStatus.OK,
    ExecutorState.MOVING: DiagnosticStatus.OK,
    ExecutorState.ARRIVED: DiagnosticStatus.OK,
    ExecutorState.ABORTED: DiagnosticStatus.WARN,
    ExecutorState.REFUSED: DiagnosticStatus.WARN,
    ExecutorState.STOPPED: DiagnosticStatus.ERROR,
}


class TrajectoryNode(Node):
    def __init__(self) -> None:
        super().__init__("trajectory_node")
        cell = load_cell(declare_cell_parameter(self))
        parameter = partial(declare, self)
        rate_hz = parameter("control_rate_hz", 50.0, "joint commands per second, the planned motions' sample rate",
                            minimum=1.0, maximum=500.0)
        grippers = GripperPositions(
            parameter("gripper_open_rad", 0.0, "gripper angle of an open keyframe", minimum=0.0, maximum=1.5707),
            parameter("gripper_closed_rad", 1.35, "gripper angle of a closed keyframe", minimum=0.0, maximum=1.5707))
        # The cell file's safety section, as the driver reads it: one set of limits for both layers.
        safety = SafetyParameters.from_cell(cell, control_period_s=1.0 / rate_hz)
        kinematics = CellKinematics(cell)
        solver = KeyframeSolver(cell, kinematics, grippers, parameter(
            "max_pitch_change_deg", DEFAULT_MAX_PITCH_CHANGE_DEG,
            "an unreachable approach is tilted in the arm's plane by at most this", minimum=0.0, maximum=90.0))
        safety_layer = SafetyLayer(cell, kinematics, safety)
        project = parameter("project_near_misses", True,
                            "move near-miss targets (under the table margin, just out of reach) onto what can be done")
        self.motion = KeyframeExecutor(
            solver, CellTrajectoryPlanner(cell), safety_layer,
            projection=TargetProjection(solver, kinematics, safety_layer) if project else None,
        )
        self.names = cell_joint_names(cell)
        self.dropped = {"keyframe": 0, "joint_states": 0}

        # Planning (IK, Ruckig, the check of every sample) on a thread of its own: the control
        # cycles never wait for it. A plain thread, not a multi-threaded executor, whose timers
        # can stop firing on a loaded machine (rclcpp#3240, rclpy#1223).
        self.planning = _PlanningThread(self._plan_keyframe)
        self.create_subscription(JointTrajectory, parameter("keyframe_topic", "/pa_bicoop/keyframe",
                                                            "keyframes of both arms (subscribed)"),
                                 self._on_keyframe, COMMAND_QOS)
        self.create_subscription(DiagnosticStatus, parameter("driver_status_topic", "/pa_bicoop/driver_status",
                                                             "the driver's status: a refusal ends the motion"),
                                 self._on_driver_status, COMMAND_QOS)
        self.create_subscription(JointState, parameter("joint_states_topic", "/joint_states", "measured joint states"),
                                 self._on_joint_state, SENSOR_QOS)
        self.create_subscription(Bool, parameter("estop_topic", "/pa_bicoop/estop", "e-stop: true engages"),
                                 self._on_estop, COMMAND_QOS)
        self.command_publisher = self.create_publisher(
            JointState, parameter("joint_command_topic", "/pa_bicoop/joint_commands",
                                  "streamed joint commands for the driver"), COMMAND_STREAM_QOS)
        # For ros2_control JointTrajectoryControllers. Off by default: dofbot_driver takes the
        # streamed commands, and two command streams for one arm would fight.
        self.controller_publishers = {
            side: self.create_publisher(
                JointTrajectory, parameter(f"{side}_controller_topic", f"/{side}_arm_controller/joint_trajectory",
                                           f"the {side} arm's whole planned trajectory"),
                COMMAND_QOS)
            for side in ("left", "right")
        } if parameter("publish_controller_trajectories", False,
                       "also publish each arm's planned trajectory for a JointTrajectoryController") else {}
        self.status_publisher = self.create_publisher(
            DiagnosticStatus, parameter("status_topic", "/pa_bicoop/trajectory_status",
                                        "the motion's state (latched), which inference_node follows"), LATCHED_QOS)
        self.sample_period_s = 1.0 / rate_hz
        self._plan_lead_s = 2 * self.sample_period_s
        # The first status ("idle": ready for a keyframe) goes out on a control cycle once the clock
        # runs and a joint state has arrived: with use_sim_time the clock reads 0 until /clock
        # arrives (a keyframe planned at time 0 would jump to its end on the next cycle), and
        # without a joint state a keyframe could only be refused.
        self._published_status: ExecutorStatus | None = None
        self._status_lock = threading.Lock()  # the planning thread and the control cycles publish it
        self.diagnostics = Diagnostics(self, hardware_id=cell.name, refresh=self._diagnose)
        self.drop_log = ReasonThrottle(self.get_logger())
        self._diagnose()
        self.create_timer(self.sample_period_s, self._on_cycle)

    def now_s(self) -> float:
        """ROS time in seconds: commands are stamped with it, so the driver's checks see real sample times."""
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_joint_state(self, msg: JointState) -> None:
        try:
            state = joint_state_to_arms(msg, self.names["left"], self.names["right"])
        except JointStateError as error:
            self.dropped["joint_states"] += 1
            self.drop_log.warn(f"joint state {str(error).partition(':')[0]}",
                               f"joint state dropped ({self.dropped['joint_states']} so far): {error}")
            return
        # Measured when the driver read them (their header stamp), not when they arrived here.
        stamp_s = state.stamp_ns * 1e-9 if state.stamp_ns else self.now_s()
        self.motion.observe_joint_state(np.concatenate([state.left.position, state.right.position]), stamp_s)

    def _on_keyframe(self, msg: JointTrajectory) -> None:
        try:
            keyframe = keyframe_from_message(msg)
        except KeyframeMessageError as error:
            self.dropped["keyframe"] += 1
            self.drop_log.error(f"keyframe {str(error).partition(':')[0]}",
                                f"keyframe dropped ({self.dropped['keyframe']} so far): {error}")
            return
        if self.get_clock().now().nanoseconds == 0:
            self.dropped["keyframe"] += 1
            self.drop_log.error("keyframe before the clock",
                                "keyframe dropped: the clock is not running yet (use_sim_time without /clock)")
            return
        self.planning.submit(keyframe)

    def _plan_keyframe(self, keyframe) -> None:
        """On the planning thread: plan, take the plan on, publish what came of it."""
        try:
            status, trajectory = self._plan(keyframe)
        except Exception as error:  # noqa: BLE001  (a bug must not end the node with the arms in motion)
            self.get_logger().error(f"planning the keyframe failed: {error!r}\n{traceback.format_exc()}")
            status, trajectory = self.motion.refuse(f"planning failed: {error!r}", keyframe.stamp_ns), None
        if status.state is ExecutorState.REFUSED:
            self.get_logger().warn(f"keyframe refused: {status.reason}")
        elif trajectory is not None and self.controller_publishers:
            samples = trajectory.sample(self.sample_period_s)
            trajectories = arm_joint_trajectories(
                samples.times, samples.positions, samples.velocities, samples.accelerations,
                (self.names["left"], self.names["right"]), stamp=self.get_clock().now().to_msg(),
            )
            for side, arm_trajectory in zip(("left", "right"), trajectories):
                self.controller_publishers[side].publish(arm_trajectory)
        self._publish_status(status)

    def _plan(self, keyframe):
        """Plan on this thread while the cycles go on: from the motion's state a lead time ahead,
        the lead as long as planning has been taking (wall time), doubled each time a plan comes
        too late for its splice time. (status, the accepted trajectory or None)."""
        for _ in range(_PLAN_ATTEMPTS):
            request = self.motion.begin_plan(keyframe, self.now_s(), lead_s=self._plan_lead_s)
            if isinstance(request, ExecutorStatus):
                return request, None
            started = time.monotonic()
            plan = self.motion.plan(request)
            took = time.monotonic() - started
            status = self.motion.finish_plan(plan)
            if status is not None:
                self._plan_lead_s = max(2 * self.sample_period_s, 1.5 * took)
                return status, plan.trajectory
            self._plan_lead_s = 2 * max(self._plan_lead_s, took)
        reason = (f"planning came too late for its splice time {_PLAN_ATTEMPTS} times "
                  f"(last lead {self._plan_lead_s:.3f} s)")
        return self.motion.refuse(reason, keyframe.stamp_ns), None

    def _on_driver_status(self, msg: DiagnosticStatus) -> None:
        if msg.message.startswith("refused") and self.motion.status.state is ExecutorState.MOVING:
            self.motion.restart_from_measured(f"driver {msg.message}")
            self.get_logger().warn(f"motion refused by the driver: {msg.message}")
            self._publish_status(self.motion.status)

    def _on_estop(self, msg: Bool) -> None:
        if msg.data:
            self.motion.engage_estop("e-stop topic")
        else:
            self.motion.release_estop()
        self._publish_status(self.motion.status)

    def _on_cycle(self) -> None:
        now = self.get_clock().now()
        output = self.motion.step(now.nanoseconds * 1e-9)
        target = output.verdict.target
        # Only motion is streamed: when holding, refused or stopped this node falls silent and the
        # driver's own watchdog holds the arms where they are (and it hears the e-stop itself).
        if output.verdict.accepted:
            self.command_publisher.publish(arms_to_joint_state(
                target[:6], target[6:], self.names["left"], self.names["right"], stamp=now.to_msg()))
        if self.motion.has_joint_state:
            self._publish_status(output.status)

    def _publish_status(self, status: ExecutorStatus) -> None:
        with self._status_lock:
            if status == self._published_status:
                return
            self._published_status = status
            self.status_publisher.publish(DiagnosticStatus(
                level=_STATUS_LEVEL[status.state],
                name="trajectory_node",
                message=status.state.value,
                values=[KeyValue(key="reason", value=status.reason),
                        KeyValue(key="keyframe_stamp_ns", value=str(status.keyframe_stamp_ns)),
                        KeyValue(key="stamp_ns", value=str(self.get_clock().now().nanoseconds))],
            ))
            self._diagnose()

    def _diagnose(self) -> None:
        """The motion's state and the drop counts, for /diagnostics."""
        status = self._published_status
        dropped = {f"dropped_{kind}": count for kind, count in self.dropped.items()}
        if status is None:
            self.diagnostics.report(DiagnosticStatus.WARN, "waiting for a joint state", dropped)
        else:
            self.diagnostics.report(_STATUS_LEVEL[status.state], status.state.value, {
                "reason": status.reason, "keyframe_stamp_ns": status.keyframe_stamp_ns, **dropped})


    def destroy_node(self) -> None:
        self.planning.stop()
        super().destroy_node()


class _PlanningThread:
    """Runs `plan(keyframe)` for each submitted keyframe, in order, on one daemon thread."""

    def __init__(self, plan: Callable[[object], None]) -> None:
        self._plan = plan
        self._keyframes: queue.SimpleQueue = queue.SimpleQueue()
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._run, name="planning", daemon=True)
        self._thread.start()

    def submit(self, keyframe) -> None:
        self._keyframes.put(keyframe)

    def stop(self, timeout_s: float = 5.0) -> None:
        """After the keyframe being planned (if any); keyframes still queued are not planned."""
        self._stopping.set()
        self._keyframes.put(None)
        self._thread.join(timeout_s)

    def _run(self) -> None:
        while True:
            keyframe = self._keyframes.get()
            if keyframe is None or self._stopping.is_set():
                return
            self._plan(keyframe)


def main(args: Sequence[str] | None = None) -> None:
    run_node(TrajectoryNode, args)


if __name__ == "__main__":
    main()
