"""Rotations: the project's Euler angles, quaternions and rotation matrices, plus angle bins.

Euler convention (the project's, inherited from RVT): angles ``(a, b, c)`` in degrees are
extrinsic rotations about the fixed x, then y, then z axes, i.e. ``R = Rz(c) @ Ry(b) @ Rx(a)``
(scipy's lowercase ``"xyz"``). Angles coming out of this module are wrapped to [0, 360), the
range the policy's rotation bins cover.

Quaternions are in ROS order ``(x, y, z, w)``; those returned are unit length with ``w >= 0``.

All functions take numpy arrays or torch tensors batched over leading dimensions and return the
kind they were given.
"""

from __future__ import annotations

import math
from types import ModuleType

import numpy

from pa_bicoop_ros.geometry.array_namespace import (
    Array,
    as_float,
    as_floats,
    astype,
    namespace,
    require_trailing_shape,
)

# Below this many machine epsilons, cos(b) is rounding noise and a, c are not separable.
_GIMBAL_LOCK_EPS_MULTIPLE = 64.0


def _matrix_from_rows(xp: ModuleType, rows: list[list[Array]]) -> Array:
    return xp.stack([xp.stack(row, -1) for row in rows], -2)


def euler_to_matrix(euler_deg: Array) -> Array:
    """Euler angles (..., 3) in degrees to rotation matrices (..., 3, 3): Rz(c) @ Ry(b) @ Rx(a)."""
    euler_deg = as_float(euler_deg)
    require_trailing_shape(euler_deg, (3,), "euler_deg")
    xp = namespace(euler_deg)
    radians = xp.deg2rad(euler_deg)
    cos_a, cos_b, cos_c = (xp.cos(radians[..., axis]) for axis in range(3))
    sin_a, sin_b, sin_c = (xp.sin(radians[..., axis]) for axis in range(3))
    return _matrix_from_rows(
        xp,
        [
            [
                cos_b * cos_c,
                sin_a * sin_b * cos_c - cos_a * sin_c,
                cos_a * sin_b * cos_c + sin_a * sin_c,
            ],
            [
                cos_b * sin_c,
                sin_a * sin_b * sin_c + cos_a * cos_c,
                cos_a * sin_b * sin_c - sin_a * cos_c,
            ],
            [-sin_b, sin_a * cos_b, cos_a * cos_b],
        ],
    )


def matrix_to_euler(matrix: Array) -> Array:
    """Rotation matrices (..., 3, 3) to Euler angles (..., 3) in degrees, wrapped to [0, 360).

    b comes from atan2(-R20, hypot(R00, R10)), accurate near +-90 where asin(-R20) is not, so
    b lies in [0, 90] or [270, 360). At gimbal lock (b = +-90) only a - c (b = 90) or a + c
    (b = -90) is defined; all of it goes into a and c is set to 0. Gradients are undefined
    exactly there, where the parameterisation itself is singular.
    """
    matrix = as_float(matrix)
    require_trailing_shape(matrix, (3, 3), "matrix")
    xp = namespace(matrix)
    r = matrix
    cos_b = xp.hypot(r[..., 0, 0], r[..., 1, 0])
    b = xp.arctan2(-r[..., 2, 0], cos_b)
    gimbal_locked = cos_b <= _GIMBAL_LOCK_EPS_MULTIPLE * xp.finfo(matrix.dtype).eps
    c = xp.where(gimbal_locked, 0.0, xp.arctan2(r[..., 1, 0], r[..., 0, 0]))
    # a is solved from Rz(c)^T R = Ry(b) Rx(a), whose middle row is (0, cos a, -sin a) whatever
    # b is. Unlike atan2(R21, R22) this stays well conditioned as cos(b) -> 0 and absorbs any
    # error in c, so the three angles always reproduce the matrix; with c = 0 it is exactly
    # the gimbal-lock fold of c into a.
    cos_c, sin_c = xp.cos(c), xp.sin(c)
    a = xp.arctan2(
        sin_c * r[..., 0, 2] - cos_c * r[..., 1, 2],
        cos_c * r[..., 1, 1] - sin_c * r[..., 0, 1],
    )
    return wrap_degrees(xp.rad2deg(xp.stack([a, b, c], -1)))


def quaternion_to_matrix(quaternion_xyzw: Array) -> Array:
    """Quaternions (..., 4) in ROS order x, y, z, w to rotation matrices (..., 3, 3).

    Quaternions need not be unit length. A zero quaternion raises ValueError on the numpy
    path; the torch path skips that data-dependent check (it would force a device sync) and
    maps a zero quaternion to the identity instead of NaN.
    """
    quaternion_xyzw = as_float(quaternion_xyzw)
    require_trailing_shape(quaternion_xyzw, (4,), "quaternion_xyzw")
    xp = namespace(quaternion_xyzw)
    squared_norm = xp.sum(quaternion_xyzw * quaternion_xyzw, -1)
    if xp is numpy and numpy.any(squared_norm == 0):
        raise ValueError("a zero-norm quaternion does not describe a rotation")
    # Scaling by 2 / |q|^2 normalises without a square root; the clip only matters for zero q.
    scale = 2.0 / xp.clip(squared_norm, xp.finfo(quaternion_xyzw.dtype).tiny, None)
    x, y, z, w = (quaternion_xyzw[..., component] for component in range(4))
    return _matrix_from_rows(
        xp,
        [
            [1.0 - scale * (y * y + z * z), scale * (x * y - z * w), scale * (x * z + y * w)],
            [scale * (x * y + z * w), 1.0 - scale * (x * x + z * z), scale * (y * z - x * w)],
            [scale * (x * z - y * w), scale * (y * z + x * w), 1.0 - scale * (x * x + y * y)],
        ],
    )


def matrix_to_quaternion(matrix: Array) -> Array:
    """Rotation matrices (..., 3, 3) to unit quaternions (..., 4), ROS order x, y, z, w, w >= 0.

    Shepperd's method: each of the four vectors below equals 4 q_k q for one component q_k,
    and the one with the largest |q_k| is used, avoiding the cancellation the trace-only
    formula suffers near 180 degrees. For exactly 180-degree rotations w = 0 and the sign of
    the result is whichever the chosen branch gives.
    """
    matrix = as_float(matrix)
    require_trailing_shape(matrix, (3, 3), "matrix")
    xp = namespace(matrix)
    r00, r01, r02 = (matrix[..., 0, column] for column in range(3))
    r10, r11, r12 = (matrix[..., 1, column] for column in range(3))
    r20, r21, r22 = (matrix[..., 2, column] for column in range(3))
    trace = r00 + r11 + r22
    scaled_quaternions = [
        xp.stack([r21 - r12, r02 - r20, r10 - r01, 1.0 + trace], -1),  # 4 w q
        xp.stack([1.0 + r00 - r11 - r22, r01 + r10, r02 + r20, r21 - r12], -1),  # 4 x q
        xp.stack([r01 + r10, 1.0 - r00 + r11 - r22, r12 + r21, r02 - r20], -1),  # 4 y q
        xp.stack([r02 + r20, r12 + r21, 1.0 - r00 - r11 + r22, r10 - r01], -1),  # 4 z q
    ]
    # The diagonal terms 4 w^2, 4 x^2, 4 y^2, 4 z^2 are ordered like trace, r00, r11, r22.
    best = xp.argmax(xp.stack([trace, r00, r11, r22], -1), -1)[..., None]
    quaternion = scaled_quaternions[0]
    for index in range(1, 4):
        quaternion = xp.where(best == index, scaled_quaternions[index], quaternion)
    # The chosen vector's norm is at least 1 (the four diagonal terms sum to 4): safe to divide.
    quaternion = quaternion / xp.sqrt(xp.sum(quaternion * quaternion, -1))[..., None]
    return xp.where(quaternion[..., 3:] < 0, -quaternion, quaternion)


def euler_to_quaternion(euler_deg: Array) -> Array:
    """Euler angles (..., 3) in degrees to canonical quaternions (..., 4), x y z w."""
    return matrix_to_quaternion(euler_to_matrix(euler_deg))


def quaternion_to_euler(quaternion_xyzw: Array) -> Array:
    """Quaternions (..., 4), x y z w, to Euler angles (..., 3) in degrees in [0, 360)."""
    return matrix_to_euler(quaternion_to_matrix(quaternion_xyzw))


def wrap_degrees(angle_deg: Array) -> Array:
    """Wrap angles in degrees to [0, 360)."""
    angle_deg = as_float(angle_deg)
    xp = namespace(angle_deg)
    wrapped = xp.remainder(angle_deg, 360.0)
    # Tiny negative angles round up to exactly 360.0; fold them back to keep the range half-open.
    return xp.where(wrapped >= 360.0, wrapped - 360.0, wrapped)


def angle_difference_deg(angle_a_deg: Array, angle_b_deg: Array) -> Array:
    """Signed shortest difference a - b in degrees, in [-180, 180)."""
    angle_a_deg, angle_b_deg = as_floats(angle_a_deg, angle_b_deg)
    return wrap_degrees(angle_a_deg - angle_b_deg + 180.0) - 180.0


def circular_distance_deg(angle_a_deg: Array, angle_b_deg: Array) -> Array:
    """Unsigned circular distance in degrees, in [0, 180]: min(d, 360 - d), d = (a - b) mod 360."""
    xp = namespace(angle_a_deg, angle_b_deg)
    return xp.abs(angle_difference_deg(angle_a_deg, angle_b_deg))


def _bin_count(resolution_deg: float) -> int:
    """Number of bins covering 360 degrees; ValueError unless the resolution divides 360."""
    if not (math.isfinite(resolution_deg) and resolution_deg > 0):
        raise ValueError(f"bin resolution must be positive degrees, got {resolution_deg}")
    count = 360.0 / resolution_deg
    if abs(count - round(count)) > 1e-9:
        raise ValueError(f"bin resolution must divide 360 degrees evenly, got {resolution_deg}")
    return round(count)


def euler_to_bins(euler_deg: Array, resolution: float = 5.0) -> Array:
    """Angles in degrees to int64 bin indices in [0, 360 / resolution).

    Bin k is centred on k * resolution. Like RVT, angles round to the nearest centre (ties to
    even), so angles within resolution / 2 below 360 fall in bin 0.
    """
    bin_count = _bin_count(resolution)
    euler_deg = as_float(euler_deg)
    xp = namespace(euler_deg)
    bins = xp.remainder(xp.round(wrap_degrees(euler_deg) / resolution), bin_count)
    return astype(bins, xp.int64)


def bins_to_euler(bins: Array, resolution: float = 5.0) -> Array:
    """Bin indices to the angles in degrees at their centres (bin * resolution)."""
    _bin_count(resolution)  # only to validate the resolution
    return as_float(bins) * resolution


def geodesic_deg(quaternion_a: numpy.ndarray, quaternion_b: numpy.ndarray) -> float:
    """Angle in degrees of the rotation between two unit quaternions (either sign of each)."""
    dot = abs(float(numpy.dot(quaternion_a, quaternion_b)))
    dot /= float(numpy.linalg.norm(quaternion_a) * numpy.linalg.norm(quaternion_b))
    return float(numpy.degrees(2 * numpy.arccos(min(1.0, dot))))
