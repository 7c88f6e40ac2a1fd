"""Pinhole camera model: intrinsics, projection, back-projection and depth -> point cloud.

Camera points are in the ROS optical frame: z forward along the optical axis, x right, y down,
so pixel u grows with x (columns) and v with y (rows).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from pa_bicoop_ros.geometry.array_namespace import (
    Array,
    as_float,
    as_floats,
    astype,
    namespace,
    require_trailing_shape,
)
from pa_bicoop_ros.geometry.se3 import apply


@dataclass(frozen=True)
class PinholeIntrinsics:
    """Intrinsics of a rectified pinhole camera (pixels), with the image size they belong to."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self) -> None:
        for name in ("fx", "fy", "cx", "cy"):
            value = getattr(self, name)
            if not math.isfinite(value):
                raise ValueError(f"intrinsics {name} must be finite, got {value}")
        if self.fx <= 0 or self.fy <= 0:
            raise ValueError(f"focal lengths must be positive, got fx={self.fx}, fy={self.fy}")
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"image size must be positive, got {self.width}x{self.height}")


class Projection(NamedTuple):
    """Pixel coordinates (..., 2) as (u, v) = (column, row), and depth (...) along the z axis."""

    uv: Array
    depth: Array


class PointCloud(NamedTuple):
    """Valid depth pixels lifted into 3D.

    ``points`` (N, 3) and ``colors`` (N, 3, or None without an image) list the True pixels
    of ``valid_mask`` (H, W) in row-major order.
    """

    points: Array
    colors: Array | None
    valid_mask: Array


def project(intrinsics: PinholeIntrinsics, points_camera: Array) -> Projection:
    """Project points (..., 3) in the camera optical frame to pixels.

    Pixel centres sit at integer coordinates. Points at or behind the camera (depth <= 0)
    get meaningless pixel coordinates: callers keep only those with depth > 0.
    """
    points_camera = as_float(points_camera)
    require_trailing_shape(points_camera, (3,), "points_camera")
    xp = namespace(points_camera)
    x, y, depth = (points_camera[..., axis] for axis in range(3))
    u = intrinsics.fx * x / depth + intrinsics.cx
    v = intrinsics.fy * y / depth + intrinsics.cy
    return Projection(xp.stack([u, v], -1), depth)


def backproject(intrinsics: PinholeIntrinsics, uv: Array, depth: Array) -> Array:
    """Lift pixels (..., 2) as (u, v) with depths (...) to points (..., 3) in the optical frame."""
    uv, depth = as_floats(uv, depth)
    require_trailing_shape(uv, (2,), "uv")
    xp = namespace(uv)
    x = (uv[..., 0] - intrinsics.cx) / intrinsics.fx * depth
    y = (uv[..., 1] - intrinsics.cy) / intrinsics.fy * depth
    return xp.stack([x, y, xp.broadcast_to(depth, x.shape)], -1)


def depth_to_points(
    depth_m: Array,
    intrinsics: PinholeIntrinsics,
    T_cell_camera: Array,
    min_depth: float = 0.0,
    max_depth: float = math.inf,
    rgb: Array | None = None,
) -> PointCloud:
    """Turn a depth image (H, W) in metres into a point cloud in the cell frame.

    Pixel (row, column) is lifted from its centre, u = column, v = row.
    ``T_cell_camera`` (4, 4) is the optical frame's pose in the cell frame. Pixels whose depth
    is zero (the sensors' "no return"), NaN, infinite, or outside [min_depth, max_depth] are
    dropped. ``rgb`` (H, W, 3), registered to the depth image and of the same array kind, gives
    the colour rows of the kept pixels, in its own dtype.
    """
    depth_m, T_cell_camera = as_floats(depth_m, T_cell_camera)
    image_shape = (intrinsics.height, intrinsics.width)
    if tuple(depth_m.shape) != image_shape:
        raise ValueError(
            f"depth image has shape {tuple(depth_m.shape)}, intrinsics expect {image_shape}"
        )
    if rgb is not None and tuple(rgb.shape) != image_shape + (3,):
        raise ValueError(f"rgb image has shape {tuple(rgb.shape)}, expected {image_shape + (3,)}")
    if min_depth > max_depth:
        raise ValueError(f"min_depth {min_depth} exceeds max_depth {max_depth}")
    xp = namespace(depth_m)
    # NaN fails every comparison, so it is dropped too; isfinite catches inf when max_depth is inf.
    in_range = (depth_m >= min_depth) & (depth_m <= max_depth)
    valid_mask = xp.isfinite(depth_m) & (depth_m > 0) & in_range
    rows, columns = xp.where(valid_mask)
    uv = xp.stack([astype(columns, depth_m.dtype), astype(rows, depth_m.dtype)], -1)
    points_camera = backproject(intrinsics, uv, depth_m[valid_mask])
    colors = None if rgb is None else rgb[valid_mask]
    return PointCloud(apply(T_cell_camera, points_camera), colors, valid_mask)
