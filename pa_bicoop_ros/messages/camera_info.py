"""sensor_msgs/CameraInfo <-> PinholeIntrinsics.

The project assumes rectified (undistorted) images, so the intrinsics come from K alone and the
distortion coefficients are only reported, never applied.
"""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Time
from sensor_msgs.msg import CameraInfo
from std_msgs.msg import Header

from pa_bicoop_ros.geometry.camera import PinholeIntrinsics


class CameraInfoError(ValueError):
    """A CameraInfo that gives no usable pinhole intrinsics."""


def intrinsics_from_camera_info(msg: CameraInfo) -> PinholeIntrinsics:
    """Intrinsics of the image that accompanies ``msg``, read from K (row-major 3x3).

    K and width/height describe the full-resolution sensor. As in ROS image_geometry, a region of
    interest (roi, in full-resolution pixels; all zeros or full frame means none) shifts the
    principal point by its offset and sets the size, then binning_x/binning_y (0 and 1 both mean
    none) divide focal lengths, principal point and size.
    """
    width, height = msg.width, msg.height
    if width == 0 or height == 0:
        raise CameraInfoError(f"CameraInfo has zero size: width={width}, height={height}")
    k = np.asarray(msg.k, dtype=np.float64)
    if k.shape != (9,):
        raise CameraInfoError(f"CameraInfo K must have 9 values, got {k.size}")
    if not np.all(np.isfinite(k)):
        raise CameraInfoError(f"CameraInfo K has non-finite values: {k.tolist()}")
    if not np.any(k):
        raise CameraInfoError("CameraInfo K is all zeros: the camera is not calibrated")
    if k[1] != 0.0:
        raise CameraInfoError(f"CameraInfo K has skew K[1]={k[1]}; only zero skew is supported")
    fx, cx, fy, cy = float(k[0]), float(k[2]), float(k[4]), float(k[5])

    roi = msg.roi
    if roi.width != 0 and roi.height != 0:
        if roi.x_offset + roi.width > width or roi.y_offset + roi.height > height:
            raise CameraInfoError(
                f"CameraInfo roi {roi.width}x{roi.height} at ({roi.x_offset}, {roi.y_offset})"
                f" does not fit in the {width}x{height} image"
            )
        cx -= roi.x_offset
        cy -= roi.y_offset
        width, height = roi.width, roi.height

    binning_x, binning_y = max(msg.binning_x, 1), max(msg.binning_y, 1)
    try:
        return PinholeIntrinsics(
            fx=fx / binning_x,
            fy=fy / binning_y,
            cx=cx / binning_x,
            cy=cy / binning_y,
            width=width // binning_x,
            height=height // binning_y,
        )
    except ValueError as error:
        raise CameraInfoError(f"CameraInfo gives invalid intrinsics: {error}") from error


def distortion_from_camera_info(msg: CameraInfo) -> tuple[str, tuple[float, ...]]:
    """(distortion model, coefficients D); informational only, since images are rectified."""
    return msg.distortion_model, tuple(float(value) for value in msg.d)


def camera_info_from_intrinsics(
    intrinsics: PinholeIntrinsics,
    frame_id: str = "",
    stamp: Time | None = None,
) -> CameraInfo:
    """CameraInfo of an ideal rectified camera: K, R = identity, P = [K | 0], plumb_bob, D = 0."""
    fx, fy, cx, cy = intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy
    camera_matrix = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    # A monocular camera: the projection matrix is K with a zero translation column (Tx = Ty = 0).
    projection = np.hstack([camera_matrix, np.zeros((3, 1))])
    return CameraInfo(
        header=Header(stamp=Time() if stamp is None else stamp, frame_id=frame_id),
        width=intrinsics.width,
        height=intrinsics.height,
        distortion_model="plumb_bob",
        d=[0.0] * 5,
        k=camera_matrix.reshape(-1),
        r=np.eye(3).reshape(-1),
        p=projection.reshape(-1),
    )
