"""sim_node: the MuJoCo cell in place of the two DoFbots and the camera; a drop-in for dofbot_driver.

It IS the dofbot_driver node (same subscriptions, services, /joint_states and diagnostics, same
safety layer) built over simulated arms (sim.sim_arm), plus:
- physics: each control cycle (one CONTROL_PERIOD_S of simulated time) the driver commands the
  servos, then the simulation steps; cycles run every CONTROL_PERIOD_S / rate_factor of wall time
  (as fast as the CPU allows when it cannot keep up: the simulated clock then runs slower). Above
  rate_factor 1 they slow down to real time while the nodes it drives are behind (sim.pacing:
  the commands trajectory_node streams during a motion older than half the driver's command
  timeout, or the expert waiting for its report), so a loaded machine records more slowly, not differently.
- /clock (rosgraph_msgs/Clock): the simulated time, monotonic across resets. Joint states, images
  and the driver's checks use it; run trajectory_node and the recorder with use_sim_time:=true.
- the cell's cameras rendered at camera_width x camera_height (intrinsics scaled by
  rendering.resized_camera) every 1 / camera_rate_hz simulated seconds (rounded to whole control
  periods: 10 Hz is every 5th cycle): rgb8 colour, 32FC1 depth
  (metres, 0 = no return) and CameraInfo on the cell file's topics, SENSOR QoS, one stamp a frame.
- episodes: parameters task (read-only: fixed at start) and seed; ~/reset (std_srvs/Trigger) starts an
  episode of the task from `seed` (the scene and both arms jump to its initial state) and then
  increments the seed parameter. A trajectory_node that was holding the previous episode's pose
  must be stopped before the reset and started after it (sim record does): it would plan from
  that pose. The expert starts once a trajectory status arrives after the reset. The
  instruction goes out on /instruction (std_msgs/String, latched) at each reset and again with
  the expert's first keyframe (so a recorder started just after the reset has it).
- /pa_bicoop/sim/task_status (diagnostic_msgs/DiagnosticStatus, latched, status_rate_hz and on
  every change): message running | done | no episode; values task, seed, episode, instruction,
  success, done, reason, keyframes, sim_time (the episode's, at its end once done), held_cycles
  (timer firings the pacing skipped since the start), detours_ns (the expert's detours so far,
  "start:end" stamps separated by spaces).
- expert mode (expert: true): the task's scripted expert publishes its keyframes on
  /pa_bicoop/keyframe, paced by /pa_bicoop/trajectory_status (sim.live_episode says how); with
  expert_detour_share > 0 it goes astray before some of them first (sim.recovery_detours), by
  expert_detour_cm and expert_detour_deg (median errors).
The arms start at home with the model's own object placement until the first ~/reset.
"""

from __future__ import annotations

import time
from functools import partial
from typing import Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.clock import ClockType
from rclpy.parameter import Parameter
from rclpy.time import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from pa_bicoop_ros.cell import CellConfig
from pa_bicoop_ros.messages.camera_info import camera_info_from_intrinsics
from pa_bicoop_ros.messages.image import numpy_to_image
from pa_bicoop_ros.messages.joint_state import JointStateError, joint_state_to_arms
from pa_bicoop_ros.messages.keyframe import keyframe_to_message
from pa_bicoop_ros.nodes.dofbot_driver import DofbotDriverNode
from pa_bicoop_ros.nodes.parameters import ParameterError, declare
from pa_bicoop_ros.nodes.ros_io import COMMAND_QOS, LATCHED_QOS, SENSOR_QOS, run_node
from pa_bicoop_ros.sim.baselines import Noise
from pa_bicoop_ros.sim.live_episode import LiveEpisode, TrajectoryReport
from pa_bicoop_ros.sim.pacing import ChainLag, CyclePacing
from pa_bicoop_ros.sim.recovery_detours import DetourSettings
from pa_bicoop_ros.sim.rendering import CameraRenderer, resized_camera, with_cameras
from pa_bicoop_ros.sim.sim_arm import SimArm, SimServos
from pa_bicoop_ros.sim.simulation import CONTROL_PERIOD_S, CellSimulation, compile_cell_model
from pa_bicoop_ros.sim.task_registry import TASKS, make_task

_NS = 1_000_000_000


class SimNode(DofbotDriverNode):
    def __init__(self) -> None:
        super().__init__("sim_node", make_arms=self._make_arms)
        rate_hz = self.get_parameter("control_rate_hz").value
        if abs(rate_hz * CONTROL_PERIOD_S - 1.0) > 1e-9:
            raise ParameterError(
                f"parameter control_rate_hz: the simulator steps at {1 / CONTROL_PERIOD_S:g} Hz, got {rate_hz}")
        # The driver's cycle, re-timed: one control period of simulated time per rate_factor of it in wall time.
        self.destroy_timer(self.control_timer)
        self.control_timer = self.create_timer(CONTROL_PERIOD_S / self.rate_factor, self._on_cycle)
        self.pacing = CyclePacing(self.rate_factor, CONTROL_PERIOD_S)
        # Commands this late are about to make the driver hold: the chain is behind.
        self.command_lag_allowance_s = 0.5 * self.driver.safety.parameters.command_timeout_s

        parameter = partial(declare, self)
        self.clock_publisher = self.create_publisher(Clock, "/clock", SENSOR_QOS)
        self.camera_publishers = {
            name: (self.create_publisher(Image, camera.topics.color, SENSOR_QOS),
                   self.create_publisher(Image, camera.topics.depth, SENSOR_QOS),
                   self.create_publisher(CameraInfo, camera.topics.camera_info, SENSOR_QOS))
            for name, camera in self.sim_cell.cameras.items()
        }
        self.instruction_publisher = self.create_publisher(
            String, parameter("instruction_topic", "/instruction", "the episode's instruction (latched)"), LATCHED_QOS)
        self.task_status_publisher = self.create_publisher(
            DiagnosticStatus, parameter("task_status_topic", "/pa_bicoop/sim/task_status",
                                        "the episode's state and outcome (latched)"), LATCHED_QOS)
        self.keyframe_publisher = self.create_publisher(
            JointTrajectory, parameter("keyframe_topic", "/pa_bicoop/keyframe", "the expert's keyframes"), COMMAND_QOS)
        self.create_subscription(DiagnosticStatus, parameter("trajectory_status_topic", "/pa_bicoop/trajectory_status",
                                                             "trajectory_node's status (paces the expert)"),
                                 self._on_trajectory_status, LATCHED_QOS)
        # The trajectory node's streamed commands, a second time: the expert waits for the arms to settle on them.
        self.create_subscription(JointState, self.get_parameter("joint_command_topic").value,
                                 self._on_streamed_command, COMMAND_QOS)
        self.create_service(Trigger, "~/reset", self._on_reset)

        self.episode: LiveEpisode | None = None
        self.episode_count = 0
        self._time_offset_s = 0.0  # simulated time of the episodes before this one
        self._trajectory_report: TrajectoryReport | None = None
        self._streamed_command: np.ndarray | None = None
        self._streamed_command_stamp_s: float | None = None  # its header stamp, on the simulated clock
        self._cycles = 0  # control cycles since the start or the last reset
        self._published_done: bool | None = None
        self.clock_publisher.publish(Clock(clock=self.ros_time().to_msg()))
        self._publish_task_status()
        status_rate_hz = parameter("status_rate_hz", 4.0, "task status messages per second", minimum=0.1, maximum=100.0)
        self.create_timer(1.0 / status_rate_hz, self._publish_task_status)

    def _make_arms(self, cell: CellConfig) -> dict[str, SimArm]:
        """The driver's arms: the simulated cell's (built here, as the driver asks for its arms)."""
        parameter = partial(declare, self)
        self.task = make_task(parameter("task", "lift_tray", "the task of every episode", choices=tuple(TASKS)))
        parameter("seed", 0, "the next ~/reset's episode seed (incremented by each reset)", minimum=0, read_only=False)
        self.expert = parameter("expert", False, "the task's scripted expert publishes the keyframes")
        self.expert_start_delay_s = parameter("expert_start_delay_s", 0.5, "expert: seconds before its first keyframe",
                                              minimum=0.0, maximum=60.0)
        noise = DetourSettings().noise
        self.detours = DetourSettings(
            share=parameter("expert_detour_share", 0.0, "expert: probability of a recovery detour before a keyframe",
                            minimum=0.0, maximum=1.0),
            noise=Noise(
                position_cm=parameter("expert_detour_cm", noise.position_cm,
                                      "expert: a detour's median position error (cm)", minimum=0.0, maximum=10.0),
                rotation_deg=parameter("expert_detour_deg", noise.rotation_deg,
                                       "expert: a detour's median rotation error (deg)", minimum=0.0, maximum=45.0)))
        self.rate_factor = parameter("rate_factor", 1.0, "simulated seconds per wall-clock second", minimum=0.01,
                                     maximum=100.0)
        # Frames fall on whole control cycles (so their stamps are exactly periodic).
        camera_rate_hz = parameter("camera_rate_hz", 10.0, "camera frames per simulated second", minimum=0.1,
                                   maximum=1.0 / CONTROL_PERIOD_S)
        self.cycles_per_frame = max(1, round(1.0 / (camera_rate_hz * CONTROL_PERIOD_S)))
        width, height = (parameter(f"camera_{size}", default, f"rendered image {size} (pixels)", minimum=1,
                                   maximum=4096)
                         for size, default in (("width", 640), ("height", 360)))
        self.sim_cell = with_cameras(cell, [resized_camera(camera, width, height) for camera in cell.cameras.values()])
        self.sim = CellSimulation(self.sim_cell, compile_cell_model(self.sim_cell, self.task), self.task.graspables)
        self.renderers = {
            name: CameraRenderer(self.sim.model, camera) for name, camera in self.sim_cell.cameras.items()}
        self.servos = SimServos(self.sim)
        self.arm_hardware_ids = {side: f"{side} DoFbot, simulated" for side in self.servos.arms}
        return self.servos.arms

    def ros_time(self) -> Time:
        """The simulated clock (monotonic across episodes)."""
        return Time(nanoseconds=round((self._time_offset_s + self.sim.time) * _NS), clock_type=ClockType.ROS_TIME)

    # --- the control cycle -------------------------------------------------------------------

    def _on_cycle(self) -> None:
        if not self.pacing.cycle_due(time.monotonic(), self._chain_behind):
            return
        super()._on_cycle()  # read back, safety check, servo command, /joint_states
        self.sim.step()
        now = self.ros_time()
        self.clock_publisher.publish(Clock(clock=now.to_msg()))
        if self.episode is not None:
            first = self.episode.keyframes == 0
            keyframe = self.episode.step(self._listened_report(), self._streamed_command, now.nanoseconds)
            if keyframe is not None:
                self.keyframe_publisher.publish(keyframe_to_message(keyframe))
                if first:
                    self.instruction_publisher.publish(String(data=self.episode.instruction))
            if self.episode.done != self._published_done:
                self._publish_task_status()
        if self._cycles % self.cycles_per_frame == 0:
            self._publish_frames(now)
        self._cycles += 1

    def _chain_behind(self) -> bool:
        report = self._listened_report()
        stamp = self._streamed_command_stamp_s
        return ChainLag(
            waiting_for_report=self.episode is not None and self.episode.waiting_for_report(report),
            trajectory_state=None if report is None else report.state,
            command_age_s=None if stamp is None else self.now_s() - stamp,
        ).behind(self.command_lag_allowance_s)

    def _listened_report(self) -> TrajectoryReport | None:
        """The trajectory node's latest status, once it listens: a keyframe published before its
        subscription matched would be lost."""
        return self._trajectory_report if self.keyframe_publisher.get_subscription_count() > 0 else None

    def _publish_frames(self, now: Time) -> None:
        stamp = now.to_msg()
        for name, renderer in self.renderers.items():
            frame = renderer.render(self.sim.data)
            frame_id = f"{name}_optical_frame"
            color, depth, info = self.camera_publishers[name]
            color.publish(numpy_to_image(frame.rgb, "rgb8", stamp, frame_id))
            depth.publish(numpy_to_image(frame.depth_m, "32FC1", stamp, frame_id))
            info.publish(camera_info_from_intrinsics(renderer.camera.intrinsics, frame_id, stamp))

    # --- inputs --------------------------------------------------------------------------------

    def _on_trajectory_status(self, msg: DiagnosticStatus) -> None:
        values = {value.key: value.value for value in msg.values}
        try:
            stamp_ns = int(values.get("keyframe_stamp_ns", "0"))
        except ValueError:
            self.get_logger().warn(f"trajectory status with a bad keyframe_stamp_ns: {values}")
            return
        self._trajectory_report = TrajectoryReport(msg.message, values.get("reason", ""), stamp_ns)

    def _on_streamed_command(self, msg: JointState) -> None:
        try:
            state = joint_state_to_arms(msg, self.names["left"], self.names["right"])
        except JointStateError:
            return  # the driver's own subscription reports and counts it
        self._streamed_command = np.concatenate([state.left.position, state.right.position])
        self._streamed_command_stamp_s = state.stamp_ns * 1e-9 if state.stamp_ns else self.now_s()

    def _on_reset(self, _request, response):
        task, seed = self.task.name, self.get_parameter("seed").value
        self._time_offset_s += self.sim.time + CONTROL_PERIOD_S  # the clock never runs backwards
        self.episode = LiveEpisode(self.task, self.sim, self.kinematics, seed, self.expert, self.expert_start_delay_s,
                                   self.detours)
        self.episode_count += 1
        self.servos.resync()
        self.restart_driver()  # the arms jumped: no command or hold position of before may apply
        self._streamed_command = self._streamed_command_stamp_s = None
        self._trajectory_report = None  # the expert waits for the trajectory node to report on the new scene
        self._cycles = 0
        self.set_parameters([Parameter("seed", value=seed + 1)])
        self.instruction_publisher.publish(String(data=self.episode.instruction))
        self._publish_task_status()
        response.success = True
        response.message = f"episode {self.episode_count}: {task} seed {seed}: {self.episode.instruction}"
        self.get_logger().info(response.message)
        return response

    def _publish_task_status(self) -> None:
        episode = self.episode
        if episode is None:
            message, values = "no episode", {"task": self.task.name, "episode": 0, "done": False}
        else:
            message = "done" if episode.done else "running"
            values = {
                "task": self.task.name, "seed": episode.seed, "episode": self.episode_count,
                "instruction": episode.instruction, "success": episode.success, "done": episode.done,
                "reason": episode.reason, "keyframes": episode.keyframes,
                "sim_time": f"{episode.duration_s if episode.done else self.sim.time:.3f}",
                "held_cycles": self.pacing.held_cycles,
                "detours_ns": " ".join(f"{start}:{end}" for start, end in episode.detours_ns),
            }
        self._published_done = None if episode is None else episode.done
        failed = episode is not None and episode.done and not episode.success
        level = DiagnosticStatus.WARN if failed else DiagnosticStatus.OK
        self.task_status_publisher.publish(DiagnosticStatus(
            level=level, name="sim_node", message=message,
            values=[KeyValue(key=key, value=str(value).lower() if isinstance(value, bool) else str(value))
                    for key, value in values.items()]))
        self.diagnostics.report(level, message, values, component="task")

    def close(self) -> None:
        for renderer in self.renderers.values():
            renderer.close()


def main(args: Sequence[str] | None = None) -> None:
    run_node(SimNode, args, on_exit=SimNode.close)


if __name__ == "__main__":
    main()
