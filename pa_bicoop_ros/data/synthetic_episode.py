"""Synthetic demonstration bags for tests and benchmarks: a table plane seen by the cell's cameras
and a scripted joint trajectory of both arms, written through the real EpisodeRecorder.

Every camera publishes colour (rgb8, a fixed pattern), depth (16UC1 millimetres of the plane z = 0
of the cell frame, exact by construction) and camera info with one header stamp per frame; joint
states (positions only, as the DoFbot driver publishes them) are stamped ``joint_offset_ns`` after
each frame.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from pathlib import Path

import numpy as np
from builtin_interfaces.msg import Time
from rclpy.serialization import serialize_message
from std_msgs.msg import String

from pa_bicoop_ros.cell.config import CellConfig
from pa_bicoop_ros.data.bag_observations import STRING_TYPE, ObservationTopics
from pa_bicoop_ros.data.episodes import EpisodeMetadata
from pa_bicoop_ros.data.recorder import EpisodeRecorder
from pa_bicoop_ros.geometry.camera import PinholeIntrinsics
from pa_bicoop_ros.messages.camera_info import camera_info_from_intrinsics
from pa_bicoop_ros.messages.image import numpy_to_image
from pa_bicoop_ros.messages.joint_state import arms_to_joint_state, cell_joint_names
from pa_bicoop_ros.perception.synthetic_depth import plane_depth_image

_NS = 1_000_000_000


def segment_trajectory(
    start: np.ndarray, segments: Sequence[tuple[np.ndarray, int]]
) -> np.ndarray:
    """Cell joint positions (n, 12): from `start`, each (target, frames) segment moves linearly to
    its target over that many frames (a target equal to the current position holds still)."""
    rows = [np.asarray(start, dtype=np.float64)]
    for target, frames in segments:
        target = np.asarray(target, dtype=np.float64)
        fractions = np.arange(1, frames + 1)[:, None] / frames
        rows.extend(rows[-1] + fractions * (target - rows[-1]))
    return np.array(rows)


def scaled_intrinsics(intrinsics: PinholeIntrinsics, width: int) -> PinholeIntrinsics:
    """The camera's intrinsics at another resolution of the same field of view."""
    scale = width / intrinsics.width
    return PinholeIntrinsics(
        fx=intrinsics.fx * scale, fy=intrinsics.fy * scale, cx=intrinsics.cx * scale, cy=intrinsics.cy * scale,
        width=width, height=round(intrinsics.height * scale),
    )


def write_synthetic_episode(
    directory: Path,
    cell: CellConfig,
    positions: np.ndarray,
    metadata: EpisodeMetadata,
    image_width: int = 64,
    rate_hz: float = 30.0,
    start_ns: int = 1_000 * _NS,
    joint_offset_ns: int = 2_000_000,
    drop_depth_frames: Collection[int] = (),
    blue_step: int = 0,
) -> Path:
    """Record one episode of len(positions) frames into `directory`; returns the bag path.

    `drop_depth_frames` lists frames whose depth images are left out, as a driver drops them.
    `blue_step` adds that much to the blue channel each frame (modulo 256), so that frames differ.
    """
    topics = ObservationTopics.from_cell(cell)
    recorder = EpisodeRecorder(directory, {**topics.required(), topics.instruction: STRING_TYPE})
    names = cell_joint_names(cell)
    cameras = []
    for name, camera in cell.cameras.items():
        intrinsics = scaled_intrinsics(camera.intrinsics, image_width)
        depth_mm = np.round(plane_depth_image(intrinsics, camera.pose_in_cell, 0.0) * 1000).astype(np.uint16)
        rows, columns = np.mgrid[0 : intrinsics.height, 0 : intrinsics.width]
        rgb = np.stack([columns * 4 % 256, rows * 4 % 256, np.full_like(rows, 128)], -1).astype(np.uint8)
        cameras.append((topics.cameras[name], intrinsics, rgb, depth_mm))
    recorder.start(metadata)
    recorder.on_message(topics.instruction, serialize_message(String(data=metadata.instruction)), start_ns)
    joints = len(positions[0]) // 2
    for frame, q in enumerate(np.asarray(positions, dtype=np.float64)):
        stamp_ns = start_ns + round(frame * _NS / rate_hz)
        stamp = _time(stamp_ns)
        for camera_topics, intrinsics, rgb, depth_mm in cameras:
            if blue_step:
                rgb = rgb.copy()
                rgb[..., 2] = (128 + frame * blue_step) % 256
            messages = (
                (camera_topics.color, numpy_to_image(rgb, "rgb8", stamp)),
                (camera_topics.depth, numpy_to_image(depth_mm, "16UC1", stamp)),
                (camera_topics.camera_info, camera_info_from_intrinsics(intrinsics, stamp=stamp)),
            )
            for topic, message in messages:
                if topic == camera_topics.depth and frame in drop_depth_frames:
                    continue
                recorder.on_message(topic, serialize_message(message), stamp_ns + 1_000_000)
        joint_ns = stamp_ns + joint_offset_ns
        state = arms_to_joint_state(q[:joints], q[joints:], names["left"], names["right"], stamp=_time(joint_ns))
        recorder.on_message(topics.joint_states, serialize_message(state), joint_ns + 500_000)
    return recorder.stop(success=metadata.success)


def _time(stamp_ns: int) -> Time:
    return Time(sec=stamp_ns // _NS, nanosec=stamp_ns % _NS)
