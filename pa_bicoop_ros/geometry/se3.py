"""Rigid transforms as 4x4 homogeneous matrices (..., 4, 4).

Naming convention: ``T_a_b`` is the pose of frame b expressed in frame a; it maps points
written in b into a. Transforms therefore chain by matching inner letters,
``compose(T_a_b, T_b_c) == T_a_c``. Poses as (position, quaternion) use the ROS quaternion
order x, y, z, w.
"""

from __future__ import annotations

import functools
import operator
from typing import NamedTuple

from pa_bicoop_ros.geometry.array_namespace import (
    Array,
    as_float,
    as_floats,
    namespace,
    require_trailing_shape,
)
from pa_bicoop_ros.geometry.rotations import matrix_to_quaternion, quaternion_to_matrix


class Pose(NamedTuple):
    """A rigid pose as position (..., 3) and unit quaternion (..., 4), x y z w with w >= 0."""

    position: Array
    quaternion_xyzw: Array


def make_transform(rotation: Array, translation: Array) -> Array:
    """Homogeneous transforms (..., 4, 4) from rotations (..., 3, 3) and translations (..., 3).

    The batch dimensions of the two broadcast against each other.
    """
    rotation, translation = as_floats(rotation, translation)
    require_trailing_shape(rotation, (3, 3), "rotation")
    require_trailing_shape(translation, (3,), "translation")
    xp = namespace(rotation)
    batch_shape = tuple(xp.broadcast_shapes(rotation.shape[:-2], translation.shape[:-1]))
    rotation = xp.broadcast_to(rotation, batch_shape + (3, 3))
    translation = xp.broadcast_to(translation, batch_shape + (3,))
    upper_rows = xp.concatenate([rotation, translation[..., None]], -1)
    bottom_row = xp.concatenate(
        [xp.zeros_like(translation), xp.ones_like(translation[..., :1])], -1
    )
    return xp.concatenate([upper_rows, bottom_row[..., None, :]], -2)


def transform_from_pose(position: Array, quaternion_xyzw: Array) -> Array:
    """Transforms (..., 4, 4) from positions (..., 3) and quaternions (..., 4), x y z w."""
    return make_transform(quaternion_to_matrix(quaternion_xyzw), position)


def pose_from_transform(transform: Array) -> Pose:
    """Split transforms (..., 4, 4) into positions and canonical quaternions (w >= 0)."""
    transform = as_float(transform)
    require_trailing_shape(transform, (4, 4), "transform")
    return Pose(transform[..., :3, 3], matrix_to_quaternion(transform[..., :3, :3]))


def compose(*transforms: Array) -> Array:
    """Chain transforms left to right: ``compose(A, B, C) == A @ B @ C``."""
    if not transforms:
        raise ValueError("compose needs at least one transform")
    transforms = as_floats(*transforms)
    for transform in transforms:
        require_trailing_shape(transform, (4, 4), "transform")
    return functools.reduce(operator.matmul, transforms)


def invert(transform: Array) -> Array:
    """Inverse transforms in closed form, (R, t) -> (R^T, -R^T t), exact for rigid motions."""
    transform = as_float(transform)
    require_trailing_shape(transform, (4, 4), "transform")
    rotation_transposed = transform[..., :3, :3].swapaxes(-1, -2)
    translation = transform[..., :3, 3:]
    return make_transform(rotation_transposed, -(rotation_transposed @ translation)[..., 0])


def apply(transform: Array, points: Array) -> Array:
    """Map points (..., N, 3) through transforms (..., 4, 4); one transform serves all N points."""
    transform, points = as_floats(transform, points)
    require_trailing_shape(transform, (4, 4), "transform")
    require_trailing_shape(points, (3,), "points")
    if points.ndim < 2:
        raise ValueError(
            f"points must have shape (..., N, 3), got {tuple(points.shape)}; "
            "use points[None] for a single point"
        )
    # Row-vector form p @ R^T + t: one matmul for all N points, no homogeneous padding needed.
    return points @ transform[..., :3, :3].swapaxes(-1, -2) + transform[..., None, :3, 3]


def relative(T_world_a: Array, T_world_b: Array) -> Array:
    """Pose of frame b expressed in frame a, ``T_a_b = invert(T_world_a) @ T_world_b``."""
    return compose(invert(T_world_a), T_world_b)
