"""The paper's two frames for the auxiliary arm's target: C_bc (base) and C_pc (primary).

In C_bc a pose is written in the shared base (cell) frame. PA-BiCoop predicts the auxiliary
arm in C_pc instead, relative to the primary arm, so that the second arm's action is learnt
as a function of the first's:

* rotation: auxiliary Euler angles relative to the primary's rotation, R_pc = R_p^T R_a, in
  the project's Euler convention (see :mod:`rotations`);
* translation: in each of the V views the policy renders, the auxiliary point's 2D offset from
  the primary's, ``offset = auxiliary - primary`` in the views' 2D (pixel) coordinates, for
  arrays shaped (..., V, 2).

Their exact SE(3) counterpart, the full relative pose, is given alongside.

The mirrored C_pc (auxiliary_frame primary_mirrored) writes a left primary's offsets and relative
rotation as the cell's mirror y -> -y shows them, so that "the other arm's side" is one direction
whichever arm is primary: :func:`mirrored_euler` is the rotation half of that reflection.
"""

from __future__ import annotations

from pa_bicoop_ros.geometry.array_namespace import Array, as_floats, namespace, require_trailing_shape
from pa_bicoop_ros.geometry.rotations import euler_to_matrix, matrix_to_euler
from pa_bicoop_ros.geometry.se3 import compose, relative


def auxiliary_euler_to_base(primary_euler_bc: Array, auxiliary_euler_pc: Array) -> Array:
    """Auxiliary Euler angles from C_pc to C_bc (degrees in, [0, 360) out): R_p @ R_pc."""
    primary_euler_bc, auxiliary_euler_pc = as_floats(primary_euler_bc, auxiliary_euler_pc)
    return matrix_to_euler(euler_to_matrix(primary_euler_bc) @ euler_to_matrix(auxiliary_euler_pc))


def auxiliary_euler_to_primary(primary_euler_bc: Array, auxiliary_euler_bc: Array) -> Array:
    """Auxiliary Euler angles from C_bc to C_pc (degrees in, [0, 360) out): R_p^T @ R_a."""
    primary_euler_bc, auxiliary_euler_bc = as_floats(primary_euler_bc, auxiliary_euler_bc)
    primary_rotation_transposed = euler_to_matrix(primary_euler_bc).swapaxes(-1, -2)
    return matrix_to_euler(primary_rotation_transposed @ euler_to_matrix(auxiliary_euler_bc))


# (M R M)_ij = m_i m_j R_ij for M = diag(1, -1, 1): the entries pairing y with x or z change sign.
_MIRROR_SIGNS = [[1.0, -1.0, 1.0], [-1.0, 1.0, -1.0], [1.0, -1.0, 1.0]]


def mirrored_euler(euler_deg: Array) -> Array:
    """Euler angles (..., 3) of the rotation seen in the mirror y -> -y, M R M with M = diag(1, -1, 1)
    (a rotation again, M being applied twice), in [0, 360). Its own inverse."""
    matrix, signs = as_floats(euler_to_matrix(euler_deg), _MIRROR_SIGNS)
    return matrix_to_euler(matrix * signs)


def mirrored_where(rows: Array, offsets: Array, euler_deg: Array, offset_signs: Array) -> tuple[Array, Array]:
    """C_pc offsets (B, V, 2) and relative Euler angles (B, 3), with the rows where `rows` (B,) is
    true as the mirror y -> -y shows them; offset_signs (V, 2) are the views' (a renderer's
    mirrored_offset_signs). Its own inverse: the same call maps the mirrored C_pc back."""
    offsets, euler_deg, offset_signs = as_floats(offsets, euler_deg, offset_signs)
    require_trailing_shape(offsets, tuple(offset_signs.shape), "offsets")
    xp = namespace(offsets)
    rows = xp.asarray(rows) != 0
    mirrored_offsets = xp.where(rows[:, None, None], offsets * offset_signs, offsets)
    return mirrored_offsets, xp.where(rows[:, None], mirrored_euler(euler_deg), euler_deg)


def offsets_from_points(primary_points_2d: Array, auxiliary_points_2d: Array) -> Array:
    """Per-view 2D offsets (..., V, 2) of the auxiliary point: auxiliary - primary."""
    primary_points_2d, auxiliary_points_2d = as_floats(primary_points_2d, auxiliary_points_2d)
    require_trailing_shape(primary_points_2d, (2,), "primary_points_2d")
    require_trailing_shape(auxiliary_points_2d, (2,), "auxiliary_points_2d")
    return auxiliary_points_2d - primary_points_2d


def points_from_offsets(primary_points_2d: Array, offsets: Array) -> Array:
    """Auxiliary 2D points (..., V, 2) from the primary's and the offsets: primary + offsets."""
    primary_points_2d, offsets = as_floats(primary_points_2d, offsets)
    require_trailing_shape(primary_points_2d, (2,), "primary_points_2d")
    require_trailing_shape(offsets, (2,), "offsets")
    return primary_points_2d + offsets


def auxiliary_pose_in_primary(T_bc_primary: Array, T_bc_auxiliary: Array) -> Array:
    """Auxiliary pose in the primary's frame (C_pc) from both poses in the base frame (C_bc)."""
    return relative(T_bc_primary, T_bc_auxiliary)


def auxiliary_pose_in_base(T_bc_primary: Array, T_pc_auxiliary: Array) -> Array:
    """Auxiliary pose in the base frame (C_bc) from its pose in the primary's frame (C_pc)."""
    return compose(T_bc_primary, T_pc_auxiliary)
