"""One camera's colour Image, depth Image and intrinsics -> a CameraFrame of the cell's cameras."""

from __future__ import annotations

import numpy as np
from sensor_msgs.msg import Image

from pa_bicoop_ros.cell.config import CameraConfig
from pa_bicoop_ros.geometry.camera import PinholeIntrinsics
from pa_bicoop_ros.messages.image import ImageConversionError, image_to_depth_m, image_to_rgb
from pa_bicoop_ros.perception.point_cloud import CameraFrame


def camera_frame_from_messages(
    color: Image, depth: Image, intrinsics: PinholeIntrinsics, camera: CameraConfig
) -> CameraFrame:
    """The registered RGB-D frame; mismatched sizes or unsupported encodings raise ImageConversionError
    (the caller's message names the camera).

    The pixels are copied: the conversions may return read-only views of the message buffers,
    which must not outlive the messages (and which torch refuses to wrap writable).
    """
    rgb, depth_m = np.array(image_to_rgb(color)), np.array(image_to_depth_m(depth))
    size = (intrinsics.height, intrinsics.width)
    if rgb.shape[:2] != size or depth_m.shape != size:
        raise ImageConversionError(
            f"colour {rgb.shape[1]}x{rgb.shape[0]}, depth {depth_m.shape[1]}x{depth_m.shape[0]} "
            f"and camera info {intrinsics.width}x{intrinsics.height} must have one size"
        )
    return CameraFrame(rgb, depth_m, intrinsics, camera.pose_in_cell, camera.depth_range)
