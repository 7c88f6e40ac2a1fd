"""inference_node: RGB-D + instruction + joint states -> the PA-BiCoop keyframe of both arms.

Parameters: cell, checkpoint (default: the shipped models/pa_bicoop_cpu.pt), device (cpu, cuda),
threads (torch intra-op threads, default 1: the node shares its CPU with the camera driver, the
trajectory node and the driver, and torch's default of one spinning thread per core made each
prediction 7-23x slower in `make demo` on 2 cores; 0 keeps torch's default), trigger ("arrived": one keyframe each
time trajectory_node reports idle, arrived, aborted or refused, closed-loop keyframe stepping, from
the first frames taken at or after the status's stamp_ns, every trigger answered in order even
when predictions take longer than the triggers' spacing, as in a replayed bag on a loaded machine;
"rate": at rate_hz, from the newest frames), rate_hz, joint_state_timeout_s, camera_timeout_s (a
camera silent for longer is reported stale), unknown_instruction ("warn": an instruction the
checkpoint was not trained on is reported; "refuse": and no keyframe follows it), topic names.
With use_sim_time:=true and `pa-bicoop replay BAG --clock` the node runs on the bag's time
(README, "Recording and replaying bags").
Subscribes: each cell camera's colour, depth and camera info (sensor-data QoS), the instruction
(std_msgs/String, latched), /joint_states, trajectory_node's status.
Publishes: the keyframe (messages/keyframe.py layout; it carries the primary arm and its
probability), the heatmap overlay (sensor_msgs/Image rgb8) and its status
(diagnostic_msgs/DiagnosticStatus, latched: latency of each stage, drops by reason, the last
refusal), the same status on /diagnostics (diagnostic_msgs/DiagnosticArray, on change and at 1 Hz).
Every prediction is checked before it is published: one with a target outside the cell's
workspace or below the table is not, and the status gives its targets (inference/engine.py).
A checkpoint made for another cell or camera set is refused at start with a clear diagnostic;
the node then stays up and publishes no keyframe.
"""

from __future__ import annotations

from collections import deque
from functools import partial
from typing import Sequence

import torch
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory

from pa_bicoop_ros.cell import load_cell
from pa_bicoop_ros.errors import InputError
from pa_bicoop_ros.inference.engine import CAMERA_TIMEOUT_S, InferenceEngine, replay_clock_hint
from pa_bicoop_ros.inference.heatmap_overlay import heatmap_overlay
from pa_bicoop_ros.messages.image import numpy_to_image
from pa_bicoop_ros.messages.keyframe import keyframe_to_message
from pa_bicoop_ros.nodes.diagnostics import Diagnostics, ReasonThrottle
from pa_bicoop_ros.nodes.parameters import declare
from pa_bicoop_ros.nodes.ros_io import COMMAND_QOS, LATCHED_QOS, SENSOR_QOS, declare_cell_parameter, run_node
from pa_bicoop_ros.policy import Policy, synthetic_observation
from pa_bicoop_ros.resources import default_checkpoint_file

TRIGGERS = ("arrived", "rate")
UNKNOWN_INSTRUCTION = ("warn", "refuse")
# trajectory_node's states after which the arms are still and wait for the next keyframe.
_READY_STATES = ("idle", "arrived", "aborted", "refused")
_CLOCK_CHECK_S = 2.0  # wall-clock period of the check that simulated time is running


class InferenceNode(Node):
    def __init__(self) -> None:
        super().__init__("inference_node")
        parameter = partial(declare, self)
        cell = load_cell(declare_cell_parameter(self))
        checkpoint = parameter("checkpoint", "", "policy; empty: the shipped one") or str(default_checkpoint_file())
        device = parameter("device", "cpu", "torch device of the policy", choices=("cpu", "cuda"))
        threads = parameter("threads", 1, "torch intra-op threads; 0: torch's default (one per core)",
                            minimum=0, maximum=256)
        self.trigger = parameter("trigger", "arrived", "arrived: a keyframe after each arrival; rate: at rate_hz",
                                 choices=TRIGGERS)
        unknown_instruction = parameter("unknown_instruction", "warn", "an instruction the checkpoint was not "
                                        "trained on: warn, or refuse (no keyframe)", choices=UNKNOWN_INSTRUCTION)
        if threads > 0:
            torch.set_num_threads(threads)
        self.keyframe_publisher = self.create_publisher(
            JointTrajectory, parameter("keyframe_topic", "/pa_bicoop/keyframe", "the predicted keyframes"), COMMAND_QOS)
        self.overlay_publisher = self.create_publisher(
            Image, parameter("overlay_topic", "/pa_bicoop/heatmaps", "the heatmap overlay (rgb8)"), SENSOR_QOS)
        self.diagnostics_publisher = self.create_publisher(
            DiagnosticStatus, parameter("diagnostics_topic", "/pa_bicoop/inference_status",
                                        "the node's own status: stage latencies, drops, refusals (latched)"),
            LATCHED_QOS)
        self.diagnostics = Diagnostics(self, hardware_id=f"policy on {device}")
        self.drop_log = ReasonThrottle(self.get_logger())
        self.engine: InferenceEngine | None = None
        self._last_diagnostic = ""
        try:
            policy = Policy.from_checkpoint(checkpoint, cell, device)
        except InputError as error:
            self._diagnose(DiagnosticStatus.ERROR, f"checkpoint refused, no keyframes will be published: {error}")
            return
        policy.predict(synthetic_observation(cell))  # warm-up: the first real frame is not the slow one
        self.engine = InferenceEngine(
            policy, cell,
            parameter("joint_state_timeout_s", 0.5, "an observation's joint state may be this far from its frame",
                      minimum=0.01, maximum=10.0),
            trained_instructions=policy.trained_instructions,
            refuse_unknown_instruction=unknown_instruction == "refuse",
            camera_timeout_s=parameter("camera_timeout_s", CAMERA_TIMEOUT_S,
                                       "a camera silent for longer is reported stale", minimum=0.01, maximum=60.0))
        # Trigger arrived: the moments still waiting for their keyframe, oldest first; each
        # observation is taken at or after its moment.
        self._triggers: deque[int] = deque()
        for name, camera in cell.cameras.items():
            self.create_subscription(Image, camera.topics.color,
                                     lambda msg, name=name: self.engine.on_color(name, msg, self.now_s()), SENSOR_QOS)
            self.create_subscription(Image, camera.topics.depth,
                                     lambda msg, name=name: self.engine.on_depth(name, msg), SENSOR_QOS)
            self.create_subscription(CameraInfo, camera.topics.camera_info,
                                     lambda msg, name=name: self.engine.on_camera_info(name, msg), SENSOR_QOS)
        self.create_subscription(String,
                                 parameter("instruction_topic", "/instruction", "the task instruction (latched)"),
                                 self._on_instruction, LATCHED_QOS)
        self.create_subscription(JointState, parameter("joint_states_topic", "/joint_states", "measured joint states"),
                                 self._on_joint_state, SENSOR_QOS)
        self.create_subscription(DiagnosticStatus, parameter("trajectory_status_topic", "/pa_bicoop/trajectory_status",
                                                             "trajectory_node's status (trigger arrived)"),
                                 self._on_trajectory_status, LATCHED_QOS)
        rate_hz = parameter("rate_hz", 2.0, "keyframes per second with trigger rate", minimum=0.01, maximum=100.0)
        period = 1.0 / rate_hz if self.trigger == "rate" else 0.02
        self.create_timer(period, self._on_timer)  # on the node's clock: the bag's with use_sim_time
        # On simulated time without a /clock the timer above never fires: a wall-clock check says so.
        self._use_sim_time = self.get_parameter("use_sim_time").value
        if self._use_sim_time:
            self.create_timer(_CLOCK_CHECK_S, self._check_clock, clock=Clock(clock_type=ClockType.STEADY_TIME))
        if policy.trained_instructions is None:
            self._diagnose(DiagnosticStatus.WARN, f"ready: {checkpoint} on {device}; the checkpoint does not list "
                           "the instructions it was trained on, so an instruction cannot be checked")
        else:
            self._diagnose(DiagnosticStatus.OK, f"ready: {checkpoint} on {device}")

    def now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_instruction(self, msg: String) -> None:
        problem = self.engine.on_instruction(msg.data)
        if problem:
            self._diagnose(DiagnosticStatus.WARN, problem)

    def _on_joint_state(self, msg: JointState) -> None:
        problem = self.engine.on_joint_state(msg, self.now_s())
        if problem:
            self.drop_log.warn(problem.partition(":")[0], problem)

    def _on_trajectory_status(self, msg: DiagnosticStatus) -> None:
        if self.trigger == "arrived" and msg.message in _READY_STATES:
            # The arms finished the last keyframe: predict the next one from what is seen from then on.
            values = {value.key: value.value for value in msg.values}
            try:
                self._triggers.append(int(values["stamp_ns"]))
            except (KeyError, ValueError):
                self._triggers.append(self.get_clock().now().nanoseconds)  # a status without its moment

    def _on_timer(self) -> None:
        if self.trigger == "arrived" and not self._triggers:
            return
        outcome = self.engine.infer(self.now_s(), self._triggers[0] if self._triggers else None)
        if outcome.rejected is not None:
            # A prediction with an unsafe target: not published; the next frame gets a new one.
            self._diagnose(DiagnosticStatus.WARN, f"keyframe not published: {outcome.problem}",
                           _prediction_figures(outcome, outcome.rejected))
            return
        if outcome.keyframe is None:
            # Not ready (no frame yet, no instruction...): try again next tick, report once.
            hint = replay_clock_hint(self._use_sim_time, True, outcome.frames_behind_trigger_s)
            problem = f"{outcome.problem}; {hint}" if hint else outcome.problem
            if problem != self._last_diagnostic:
                self._diagnose(DiagnosticStatus.WARN, problem)
            return
        if self._triggers:
            self._triggers.popleft()
        self.keyframe_publisher.publish(keyframe_to_message(outcome.keyframe))
        self.overlay_publisher.publish(numpy_to_image(heatmap_overlay(outcome.prediction.heatmaps), "rgb8",
                                                      stamp=self.get_clock().now().to_msg(), frame_id="heatmaps"))
        self._diagnose(DiagnosticStatus.OK, f"keyframe published, primary {outcome.keyframe.primary_arm}",
                       _prediction_figures(outcome, outcome.keyframe))

    def _check_clock(self) -> None:
        if self.get_clock().now().nanoseconds == 0:  # simulated time that has not started
            problem = replay_clock_hint(True, False, None)
            if problem != self._last_diagnostic:
                self._diagnose(DiagnosticStatus.WARN, problem)

    def _diagnose(self, level: int, message: str, figures: dict | None = None) -> None:
        self._last_diagnostic = message
        values = {key: value if isinstance(value, str) else f"{value:.2f}" for key, value in (figures or {}).items()}
        if self.engine is not None:
            values.update({f"dropped_{kind}": str(count) for kind, count in self.engine.dropped.items()})
            values["frames_dropped"] = str(self.engine.frames_dropped)
        if level != DiagnosticStatus.OK:
            self.get_logger().warn(message)
        self.diagnostics_publisher.publish(DiagnosticStatus(
            level=level, name="inference_node", message=message,
            values=[KeyValue(key=key, value=value) for key, value in values.items()]))
        self.diagnostics.report(level, message, values)


def _prediction_figures(outcome, keyframe) -> dict:
    """A prediction's stage latencies, both targets and the primary arm's probability."""
    timings = outcome.timings
    return {
        "cloud_ms": timings.cloud_ms, "render_ms": timings.render_ms, "forward_ms": timings.forward_ms,
        "decode_ms": timings.decode_ms, "total_ms": timings.total_ms,
        "primary_probability": keyframe.primary_probability,
        "stamp_ns": str(keyframe.stamp_ns),  # the observation's
        "left_target_m": str([round(float(v), 4) for v in keyframe.left.position]),
        "right_target_m": str([round(float(v), 4) for v in keyframe.right.position]),
    }


def main(args: Sequence[str] | None = None) -> None:
    run_node(InferenceNode, args)


if __name__ == "__main__":
    main()
