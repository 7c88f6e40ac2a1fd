"""A short-lived rclpy node that takes one camera's RGB-D frames and the joint states from live topics.

For `pa-bicoop calibrate camera --live` and `cell check --live`: the same frames a bag would give
(data.alignment's rule: colour with the depth and camera_info nearest in stamp, each with the
joint state nearest in stamp), taken one after another as they arrive, until enough or the time is up.
"""

from __future__ import annotations

import time
from collections import deque

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import CameraInfo, Image, JointState

from pa_bicoop_ros.calibration.extrinsics import CalibrationError
from pa_bicoop_ros.calibration.recorded_frames import RecordedFrames, camera_topics
from pa_bicoop_ros.cell.config import ARM_SIDES, CellConfig
from pa_bicoop_ros.data.alignment import AlignmentSettings, nearest_index
from pa_bicoop_ros.inference.frame_sync import RGBDSynchroniser, stamp_ns
from pa_bicoop_ros.messages.camera_frame import camera_frame_from_messages
from pa_bicoop_ros.messages.camera_info import intrinsics_from_camera_info
from pa_bicoop_ros.messages.joint_state import cell_joint_names, joint_state_to_arms
from pa_bicoop_ros.nodes.ros_io import SENSOR_QOS

def capture_frames(cell: CellConfig, camera_name: str, frames: int, timeout_s: float,
                   joint_states: str = "/joint_states") -> RecordedFrames:
    """`frames` frames of the camera from its topics; CalibrationError naming the silent topic after `timeout_s`."""
    topics = camera_topics(cell, camera_name).cameras[camera_name]
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node("pa_bicoop_camera_capture", context=context)
        alignment = AlignmentSettings()
        sync = RGBDSynchroniser(alignment)
        states: deque[JointState] = deque(maxlen=50)
        heard: dict[str, int] = {topics.color: 0, topics.depth: 0, topics.camera_info: 0, joint_states: 0}

        def counted(topic, handler):
            def callback(msg):
                heard[topic] += 1
                handler(msg)
            return callback

        node.create_subscription(Image, topics.color, counted(topics.color, sync.add_color), SENSOR_QOS)
        node.create_subscription(Image, topics.depth, counted(topics.depth, sync.add_depth), SENSOR_QOS)
        node.create_subscription(CameraInfo, topics.camera_info, counted(topics.camera_info, sync.add_camera_info),
                                 SENSOR_QOS)
        node.create_subscription(JointState, joint_states, counted(joint_states, states.append), SENSOR_QOS)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        names = cell_joint_names(cell)
        taken, positions, stamps = [], [], []
        deadline = time.monotonic() + timeout_s
        while len(taken) < frames and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
            frame = sync.frame(None)
            nearest = -1 if frame is None else nearest_index([stamp_ns(s) for s in states], frame.stamp_ns,
                                                             alignment.joint_tolerance_ns)
            if nearest < 0:
                continue
            state = states[nearest]
            sync.consume(frame)
            try:
                intrinsics = intrinsics_from_camera_info(frame.camera_info)
                taken.append(camera_frame_from_messages(frame.color, frame.depth, intrinsics,
                                                        cell.cameras[camera_name]))
                arms = joint_state_to_arms(state, names["left"], names["right"])
            except ValueError as error:
                raise CalibrationError(f"camera {camera_name}: {error}") from None
            positions.append(np.concatenate([getattr(arms, side).position for side in ARM_SIDES]))
            stamps.append(frame.stamp_ns)
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    if len(taken) < frames:
        silent = [topic for topic, count in heard.items() if count == 0]
        why = f"nothing on {', '.join(silent)}" if silent else "colour, depth and joint states never matched in stamp"
        raise CalibrationError(
            f"{len(taken)} of {frames} frames of camera {camera_name} in {timeout_s:g} s: {why} "
            "(is the camera driver running on the cell file's topics, and the arms' driver?)"
        )
    return RecordedFrames(taken, np.array(positions), np.array(stamps), len(taken))
