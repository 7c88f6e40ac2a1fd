"""The recording session's cell over ROS (data/record_session.py's SessionCell): recorder, cameras, arms.

In one process: the recorder node (nodes/recorder_node.py, its episodes started and stopped by
direct calls, not services) and a `record_session` node that follows each cell camera's
camera_info (its size and, from the stamps, its frame rate), calls the driver's ~/set_teach_mode
(dofbot_driver, or sim_node over the simulator) and, for the reset to the ready pose, publishes
a keyframe of the cell's home pose to trajectory_node and waits for its status to say arrived.
Both nodes spin in a background thread; the session calls from the main thread.
"""

from __future__ import annotations

import sys
import threading
import time
from collections import deque
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import CameraInfo
from std_srvs.srv import SetBool
from trajectory_msgs.msg import JointTrajectory

from pa_bicoop_ros.cell import CellConfig
from pa_bicoop_ros.data.episodes import EpisodeMetadata
from pa_bicoop_ros.data.recorder import RecorderStatus
from pa_bicoop_ros.data.session_profile import CameraProfile, SessionProfile, file_sha256
from pa_bicoop_ros.geometry.rotations import matrix_to_quaternion
from pa_bicoop_ros.keyframe import ArmTarget, BimanualKeyframe
from pa_bicoop_ros.kinematics.cell_model import CellKinematics
from pa_bicoop_ros.messages.keyframe import keyframe_to_message
from pa_bicoop_ros.nodes.recorder_node import RecorderNode, RecorderSettings
from pa_bicoop_ros.nodes.ros_io import COMMAND_QOS, LATCHED_QOS, SENSOR_QOS

KEYFRAME_TOPIC = "/pa_bicoop/keyframe"
TRAJECTORY_STATUS_TOPIC = "/pa_bicoop/trajectory_status"
_CAMERA_FRAMES = 8  # camera_info messages that give a camera's rate
_WAIT_S = 30.0  # for the cameras, a service, the arms to reach the ready pose
_RESEND_S = 3.0  # the ready keyframe again when trajectory_node has not answered it


class SessionCellError(RuntimeError):
    """The rig does not answer as the session needs (no camera, no teach-mode service, ...)."""


class RosSessionCell:
    def __init__(self, cell: CellConfig, cell_file: Path, recorder: RecorderSettings,
                 driver: str = "dofbot_driver") -> None:
        self.cell, self.cell_file = cell, cell_file
        self.recorder_settings = recorder
        self.recorder_node = RecorderNode(recorder)
        self.recorder = self.recorder_node.recorder
        self.node = Node("record_session")
        self._lock = threading.Lock()
        self._camera_info: dict[str, deque] = {name: deque(maxlen=_CAMERA_FRAMES) for name in cell.cameras}
        for name, camera in cell.cameras.items():
            self.node.create_subscription(CameraInfo, camera.topics.camera_info,
                                          lambda msg, name=name: self._on_camera_info(name, msg), SENSOR_QOS)
        self._teach = self.node.create_client(SetBool, f"/{driver.strip('/')}/set_teach_mode")
        self._keyframes = self.node.create_publisher(JointTrajectory, KEYFRAME_TOPIC, COMMAND_QOS)
        self._trajectory_state: tuple[str, str, int] = ("", "", -1)  # state, reason, keyframe stamp
        self.node.create_subscription(DiagnosticStatus, TRAJECTORY_STATUS_TOPIC, self._on_trajectory_status,
                                      LATCHED_QOS)
        # One thread for every callback (they are short): rclpy's multi-threaded executor can stop
        # serving a callback group on a loaded machine (docs/control.md).
        self._executor = SingleThreadedExecutor()
        self._executor.add_node(self.recorder_node)
        self._executor.add_node(self.node)
        self._spinner = threading.Thread(target=self._executor.spin, name="session-spin", daemon=True)
        self._spinner.start()

    def close(self) -> None:
        """Stop the callbacks, then close an episode still open (kept, as `pa-bicoop record` does).
        A callback that does not return within _WAIT_S does not keep the episode from being closed."""
        if not self._executor.shutdown(timeout_sec=_WAIT_S):
            print(f"record_session: callbacks still running after {_WAIT_S:g} s; closing the episode anyway",
                  file=sys.stderr)
        self._spinner.join(timeout=_WAIT_S)
        self.recorder_node.close()
        self.node.destroy_node()
        self.recorder_node.destroy_node()

    # --- SessionCell ---------------------------------------------------------------------------

    def profile(self) -> SessionProfile:
        deadline = time.monotonic() + _WAIT_S
        while True:
            with self._lock:
                waiting = [name for name, infos in self._camera_info.items() if len(infos) < _CAMERA_FRAMES]
            if not waiting:
                break
            if time.monotonic() > deadline:
                topics = ", ".join(self.cell.cameras[name].topics.camera_info for name in waiting)
                raise SessionCellError(f"no camera_info (or fewer than {_CAMERA_FRAMES} in {_WAIT_S:g} s) on {topics}: "
                                       "is the camera driver (or sim_node) running?")
            time.sleep(0.1)
        with self._lock:
            cameras = {name: _camera_profile(list(infos)) for name, infos in self._camera_info.items()}
        settings = self.recorder_settings
        return SessionProfile(
            topics=sorted(f"{topic}:{type_name}" for topic, type_name in self.recorder.topics.items()),
            cameras=cameras, cell_file=str(self.cell_file), cell_sha256=file_sha256(self.cell_file),
            max_rates=sorted(filter(None, settings.max_rates)), depth_millimetres=settings.depth_millimetres)

    def expected_rates(self) -> dict[str, float]:
        rates = {}
        with self._lock:
            for name, infos in self._camera_info.items():
                if len(infos) >= 2:
                    topics = self.cell.cameras[name].topics
                    rate = _camera_profile(list(infos)).rate_hz
                    rates.update({topics.color: rate, topics.depth: rate, topics.camera_info: rate})
        return rates

    def start_episode(self, metadata: EpisodeMetadata) -> Path:
        return self.recorder.start(metadata)

    def stop_episode(self, success: bool | None, notes: str) -> Path:
        return self.recorder.stop(success=success, notes=notes)

    def discard_episode(self) -> Path:
        return self.recorder.discard()

    def status(self) -> RecorderStatus:
        return self.recorder.status()

    def set_teach_mode(self, enabled: bool) -> None:
        if not self._teach.wait_for_service(timeout_sec=_WAIT_S):
            raise SessionCellError(f"no {self._teach.srv_name} service in {_WAIT_S:g} s: start the driver "
                                   "(--driver names it) or record without teach mode (--no-teach)")
        future = self._teach.call_async(SetBool.Request(data=enabled))
        deadline = time.monotonic() + _WAIT_S
        while not future.done():
            if time.monotonic() > deadline:
                raise SessionCellError(f"{self._teach.srv_name} did not answer in {_WAIT_S:g} s")
            time.sleep(0.02)
        response = future.result()
        if not response.success:
            raise SessionCellError(f"{self._teach.srv_name} refused teach mode {'on' if enabled else 'off'}: "
                                   f"{response.message}")

    def move_to_ready(self) -> None:
        """The cell's home pose as a keyframe to trajectory_node; returns once it has arrived.

        Sent once trajectory_node subscribes and has reported a status (it drops a keyframe that comes
        before its clock runs), and again while no status answers it (a volatile keyframe published
        before the subscription matched is lost); a status answers the keyframe whose stamp it names."""
        poses = CellKinematics(self.cell).home_tool_poses()
        targets = {side: ArmTarget(pose[:3, 3], matrix_to_quaternion(pose[:3, :3]), gripper_closed=False,
                                   ignore_collisions=False) for side, pose in poses.items()}
        deadline = time.monotonic() + _WAIT_S
        stamp, sent_at = None, 0.0
        while True:
            with self._lock:
                state, reason, answered_stamp = self._trajectory_state
            answered = stamp is not None and answered_stamp == stamp
            if answered and state == "arrived":
                return
            if answered and state in ("aborted", "refused", "stopped"):
                raise SessionCellError(f"trajectory_node did not reach the ready pose: {state} ({reason})")
            if time.monotonic() > deadline:
                raise SessionCellError(f"the arms did not reach the ready pose in {_WAIT_S:g} s "
                                       f"(is trajectory_node running? its last status: {state or 'none'})")
            listening = state and self._keyframes.get_subscription_count() > 0
            if listening and not answered and time.monotonic() - sent_at > _RESEND_S:
                stamp = self.node.get_clock().now().nanoseconds
                self._keyframes.publish(keyframe_to_message(BimanualKeyframe(
                    targets["left"], targets["right"], "left", 1.0, stamp, "cell")))
                sent_at = time.monotonic()
            time.sleep(0.05)

    # --- callbacks -----------------------------------------------------------------------------

    def _on_camera_info(self, name: str, msg: CameraInfo) -> None:
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        with self._lock:
            self._camera_info[name].append((msg.width, msg.height, stamp, time.monotonic_ns()))

    def _on_trajectory_status(self, msg: DiagnosticStatus) -> None:
        values = {entry.key: entry.value for entry in msg.values}
        with self._lock:
            self._trajectory_state = (msg.message, values.get("reason", ""), int(values.get("keyframe_stamp_ns", -1)))


def _camera_profile(infos: list[tuple[int, int, int, int]]) -> CameraProfile:
    """Size of the newest camera_info; rate from the stamps (arrival times when the stamps do not advance)."""
    width, height = infos[-1][0], infos[-1][1]
    for column in (2, 3):
        span_ns = infos[-1][column] - infos[0][column]
        if span_ns > 0:
            return CameraProfile(width, height, round((len(infos) - 1) * 1e9 / span_ns, 1))
    return CameraProfile(width, height, 0.0)


def start_session_cell(cell: CellConfig, cell_file: Path, recorder: RecorderSettings, driver: str) -> RosSessionCell:
    """rclpy without its signal handlers: Ctrl-C reaches the session as KeyboardInterrupt with the
    context still valid, so the cell closes in order (rclpy's own would invalidate it first)."""
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    try:
        return RosSessionCell(cell, cell_file, recorder, driver)
    except BaseException:
        rclpy.shutdown()
        raise


def stop_session_cell(session_cell: RosSessionCell) -> None:
    try:
        session_cell.close()
    finally:
        if rclpy.ok():
            rclpy.shutdown()
