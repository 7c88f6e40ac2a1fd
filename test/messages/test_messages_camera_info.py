"""sensor_msgs/CameraInfo <-> PinholeIntrinsics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from sensor_msgs.msg import CameraInfo, RegionOfInterest

from pa_bicoop_ros.geometry.camera import PinholeIntrinsics
from pa_bicoop_ros.messages.camera_info import (
    CameraInfoError,
    camera_info_from_intrinsics,
    distortion_from_camera_info,
    intrinsics_from_camera_info,
)


def realsense_like_info(**fields: object) -> CameraInfo:
    """A calibrated 1280x720 camera: fx=910, fy=912, cx=641.5, cy=362.25."""
    info = CameraInfo(
        width=1280,
        height=720,
        distortion_model="plumb_bob",
        d=[0.1, -0.2, 0.001, 0.002, 0.0],
        k=np.array([910.0, 0.0, 641.5, 0.0, 912.0, 362.25, 0.0, 0.0, 1.0]),
    )
    for name, value in fields.items():
        setattr(info, name, value)
    return info


def test_intrinsics_are_read_from_k() -> None:
    assert intrinsics_from_camera_info(realsense_like_info()) == PinholeIntrinsics(
        fx=910.0, fy=912.0, cx=641.5, cy=362.25, width=1280, height=720
    )


def test_binning_of_one_or_zero_changes_nothing() -> None:
    unbinned = intrinsics_from_camera_info(realsense_like_info())
    assert intrinsics_from_camera_info(realsense_like_info(binning_x=1, binning_y=1)) == unbinned


def test_binning_two_halves_intrinsics_and_size() -> None:
    binned = intrinsics_from_camera_info(realsense_like_info(binning_x=2, binning_y=2))
    assert binned == PinholeIntrinsics(
        fx=455.0, fy=456.0, cx=320.75, cy=181.125, width=640, height=360
    )


def test_binning_applies_per_axis() -> None:
    binned = intrinsics_from_camera_info(realsense_like_info(binning_x=4, binning_y=1))
    assert (binned.fx, binned.cx, binned.width) == (227.5, 160.375, 320)
    assert (binned.fy, binned.cy, binned.height) == (912.0, 362.25, 720)


def test_roi_shifts_the_principal_point_and_sets_the_size() -> None:
    roi = RegionOfInterest(x_offset=100, y_offset=50, width=640, height=480)
    cropped = intrinsics_from_camera_info(realsense_like_info(roi=roi))
    assert cropped == PinholeIntrinsics(
        fx=910.0, fy=912.0, cx=541.5, cy=312.25, width=640, height=480
    )


def test_roi_is_in_full_resolution_pixels_before_binning() -> None:
    roi = RegionOfInterest(x_offset=100, y_offset=50, width=640, height=480)
    cropped = intrinsics_from_camera_info(realsense_like_info(roi=roi, binning_x=2, binning_y=2))
    assert cropped == PinholeIntrinsics(
        fx=455.0, fy=456.0, cx=270.75, cy=156.125, width=320, height=240
    )


def test_full_frame_roi_is_no_roi() -> None:
    full = RegionOfInterest(x_offset=0, y_offset=0, width=1280, height=720)
    assert intrinsics_from_camera_info(
        realsense_like_info(roi=full)
    ) == intrinsics_from_camera_info(realsense_like_info())


def test_roi_outside_the_image_is_rejected() -> None:
    roi = RegionOfInterest(x_offset=700, y_offset=0, width=640, height=480)
    with pytest.raises(CameraInfoError, match=r"roi 640x480 at \(700, 0\) .* 1280x720"):
        intrinsics_from_camera_info(realsense_like_info(roi=roi))


def test_zero_k_means_uncalibrated() -> None:
    with pytest.raises(CameraInfoError, match="all zeros: the camera is not calibrated"):
        intrinsics_from_camera_info(realsense_like_info(k=np.zeros(9)))


def test_skew_is_rejected() -> None:
    k = np.array([910.0, 1.5, 641.5, 0.0, 912.0, 362.25, 0.0, 0.0, 1.0])
    with pytest.raises(CameraInfoError, match=r"skew K\[1\]=1.5"):
        intrinsics_from_camera_info(realsense_like_info(k=k))


def test_non_finite_k_is_rejected() -> None:
    k = np.array([910.0, 0.0, math.nan, 0.0, 912.0, 362.25, 0.0, 0.0, 1.0])
    with pytest.raises(CameraInfoError, match="non-finite"):
        intrinsics_from_camera_info(realsense_like_info(k=k))


@pytest.mark.parametrize("width, height", [(0, 720), (1280, 0)])
def test_zero_size_is_rejected(width: int, height: int) -> None:
    with pytest.raises(CameraInfoError, match=f"zero size: width={width}, height={height}"):
        intrinsics_from_camera_info(realsense_like_info(width=width, height=height))


def test_invalid_focal_length_is_reported_as_camera_info_error() -> None:
    k = np.array([-910.0, 0.0, 641.5, 0.0, 912.0, 362.25, 0.0, 0.0, 1.0])
    with pytest.raises(CameraInfoError, match="invalid intrinsics: focal lengths must be"):
        intrinsics_from_camera_info(realsense_like_info(k=k))


def test_distortion_is_reported() -> None:
    model, coefficients = distortion_from_camera_info(realsense_like_info())
    assert model == "plumb_bob"
    assert coefficients == (0.1, -0.2, 0.001, 0.002, 0.0)


def test_camera_info_from_intrinsics_describes_an_ideal_rectified_camera() -> None:
    intrinsics = PinholeIntrinsics(fx=600.0, fy=601.0, cx=319.5, cy=239.5, width=640, height=480)
    info = camera_info_from_intrinsics(intrinsics, frame_id="cam", stamp=Time(sec=3, nanosec=4))
    header = info.header
    assert (header.frame_id, header.stamp.sec, header.stamp.nanosec) == ("cam", 3, 4)
    assert (info.width, info.height) == (640, 480)
    np.testing.assert_array_equal(info.k, [600, 0, 319.5, 0, 601, 239.5, 0, 0, 1])
    np.testing.assert_array_equal(info.r, np.eye(3).reshape(-1))
    np.testing.assert_array_equal(info.p, [600, 0, 319.5, 0, 0, 601, 239.5, 0, 0, 0, 1, 0])
    assert info.distortion_model == "plumb_bob"
    assert list(info.d) == [0.0] * 5
    assert intrinsics_from_camera_info(info) == intrinsics
