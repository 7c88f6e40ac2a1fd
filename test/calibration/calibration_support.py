"""Rendered board frames and the bags a rig would record of them, for the calibration tests."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from builtin_interfaces.msg import Time
from rclpy.serialization import serialize_message

from pa_bicoop_ros.calibration.board import BoardSpec
from pa_bicoop_ros.calibration.extrinsics import DEFAULT_BOARD_POSE, board_pose
from pa_bicoop_ros.calibration.self_test import perturbed_pose, render_board_frames
from pa_bicoop_ros.cell.config import CellConfig
from pa_bicoop_ros.data.bag_observations import CAMERA_INFO_TYPE, IMAGE_TYPE, JOINT_STATE_TYPE
from pa_bicoop_ros.data.recorder import EpisodeRecorder
from pa_bicoop_ros.messages.camera_info import camera_info_from_intrinsics
from pa_bicoop_ros.messages.image import numpy_to_image
from pa_bicoop_ros.messages.joint_state import arms_to_joint_state, cell_joint_names
from pa_bicoop_ros.sim.rendering import resized_camera

_NS = 1_000_000_000


@dataclasses.dataclass(frozen=True, eq=False)
class RenderedBoard:
    frames: list  # CameraFrames of the true (perturbed) camera
    T_cell_camera_true: np.ndarray
    T_cell_board: np.ndarray  # as drawn
    intrinsics: object


def render_perturbed(cell: CellConfig, width: int, height: int, frames: int = 2, seed: int = 0,
                     T_cell_board=None) -> RenderedBoard:
    rng = np.random.default_rng(seed)
    nominal = resized_camera(cell.cameras["front"], width, height)
    true_pose = perturbed_pose(nominal.pose_in_cell, 0.02, 3.0, rng)
    camera = dataclasses.replace(nominal, pose_in_cell=true_pose)
    T_cell_board = board_pose(DEFAULT_BOARD_POSE) if T_cell_board is None else T_cell_board
    rendered, drawn = render_board_frames(cell, camera, BoardSpec(), T_cell_board, frames, rng)
    return RenderedBoard(rendered, true_pose, drawn, camera.intrinsics)


def write_camera_bag(
    directory: Path, cell: CellConfig, board: RenderedBoard, q_cell: np.ndarray, camera_info: bool = True,
    depth_scale: float = 1.0
) -> Path:
    """A bag as the rig records it: colour rgb8, depth 32FC1, camera_info, /joint_states at 10 Hz."""
    topics = cell.cameras["front"].topics
    recorded = {topics.color: IMAGE_TYPE, topics.depth: IMAGE_TYPE, "/joint_states": JOINT_STATE_TYPE}
    if camera_info:
        recorded[topics.camera_info] = CAMERA_INFO_TYPE
    recorder = EpisodeRecorder(directory, recorded)
    recorder.start()
    names = cell_joint_names(cell)
    for number, frame in enumerate(board.frames):
        stamp_ns = 100 * _NS + number * _NS // 10
        stamp = Time(sec=stamp_ns // _NS, nanosec=stamp_ns % _NS)
        messages = [
            (topics.color, numpy_to_image(frame.rgb, "rgb8", stamp)),
            (topics.depth, numpy_to_image((frame.depth_m * depth_scale).astype(np.float32), "32FC1", stamp)),
            ("/joint_states", arms_to_joint_state(q_cell[:6], q_cell[6:], names["left"], names["right"], stamp=stamp)),
        ]
        if camera_info:
            messages.append((topics.camera_info, camera_info_from_intrinsics(board.intrinsics, stamp=stamp)))
        for topic, message in messages:
            recorder.on_message(topic, serialize_message(message), stamp_ns)
    return recorder.stop()
