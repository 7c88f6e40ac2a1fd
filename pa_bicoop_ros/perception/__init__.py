"""Perception: RGB-D frames -> fused point cloud -> RVT-style orthographic virtual views.

torch is imported by the renderer and the batching; the ROS nodes import this package only
where they need them.
"""

from pa_bicoop_ros.perception.point_cloud import (
    CameraFrame,
    batch_point_clouds,
    fuse_point_cloud,
    lifting_stride,
    strided_intrinsics,
)
from pa_bicoop_ros.perception.virtual_views import (
    CHANNELS,
    EMPTY_DEPTH,
    RVT1_VIEWS,
    RVT2_VIEWS,
    VIEW_AXES,
    VirtualViews,
)

__all__ = [
    "CHANNELS",
    "CameraFrame",
    "EMPTY_DEPTH",
    "RVT1_VIEWS",
    "RVT2_VIEWS",
    "VIEW_AXES",
    "VirtualViews",
    "batch_point_clouds",
    "fuse_point_cloud",
    "lifting_stride",
    "strided_intrinsics",
]
