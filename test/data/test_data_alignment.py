"""The one pairing rule (data.alignment) and that the dataset builder and inference both apply it."""

import numpy as np
from builtin_interfaces.msg import Time
from sensor_msgs.msg import CameraInfo, Image

from pa_bicoop_ros.data.alignment import AlignmentSettings, nearest_index, nearest_indices
from pa_bicoop_ros.inference.frame_sync import RGBDSynchroniser


def test_nearest_within_the_tolerance_ties_to_the_earlier_in_any_order():
    stamps = [300, 100, 200, 250]  # unsorted: indices are into this order
    assert nearest_indices(stamps, [100, 149, 151, 225, 290, 400], 50).tolist() == [1, 1, 2, 2, 0, -1]
    assert nearest_index(stamps, 225, 50) == 2  # 200 and 250 are as near: the earlier
    assert nearest_index([], 5, 100) == -1
    assert nearest_indices([7, 7], [7], 0).tolist() == [0]


def _stamped(kind, stamp_ns):
    message = kind()
    message.header.stamp = Time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
    return message


def test_inference_pairs_colour_depth_and_info_with_the_dataset_tolerance():
    settings = AlignmentSettings()
    tolerance = settings.camera_tolerance_ns
    sync = RGBDSynchroniser(settings)
    assert sync.tolerance_ns == tolerance == 15_000_000
    sync.add_color(_stamped(Image, 1_000_000_000))
    sync.add_depth(_stamped(Image, 1_000_000_000 + tolerance + 1))  # just beyond: no pair
    sync.add_camera_info(_stamped(CameraInfo, 1_000_000_000))
    assert sync.frame(None) is None
    sync.add_depth(_stamped(Image, 1_000_000_000 + tolerance))
    frame = sync.frame(None)
    assert frame is not None and frame.stamp_ns == 1_000_000_000
    # Camera info is paired by stamp as well, never simply the newest.
    sync.add_color(_stamped(Image, 2_000_000_000))
    sync.add_depth(_stamped(Image, 2_000_000_000))
    assert sync.frame(1_500_000_000) is None
    sync.add_camera_info(_stamped(CameraInfo, 2_000_000_000))
    assert sync.frame(1_500_000_000).camera_info.header.stamp.sec == 2
    # Another camera's frame is found by the reference stamp, within the same tolerance.
    assert sync.frame_near(2_000_000_000 + tolerance).stamp_ns == 2_000_000_000
    assert sync.frame_near(2_000_000_000 + tolerance + 1) is None
    assert np.isclose(settings.joint_tolerance_ns, 50_000_000)
