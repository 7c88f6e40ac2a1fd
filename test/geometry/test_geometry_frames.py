"""The paper's C_pc <-> C_bc conversions for the auxiliary arm, and the mirrored C_pc."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal

from pa_bicoop_ros.geometry.frames import (
    auxiliary_euler_to_base,
    auxiliary_euler_to_primary,
    auxiliary_pose_in_base,
    auxiliary_pose_in_primary,
    mirrored_euler,
    mirrored_where,
    offsets_from_points,
    points_from_offsets,
)
from pa_bicoop_ros.geometry.rotations import euler_to_matrix
from pa_bicoop_ros.geometry.se3 import make_transform

PROPERTY = settings(max_examples=200, deadline=None)
angles_deg = st.floats(-360.0, 360.0)
eulers = st.tuples(angles_deg, angles_deg, angles_deg).map(np.array)
seeds = st.integers(0, 2**32 - 1)


@PROPERTY
@given(eulers, eulers)
def test_to_primary_inverts_to_base(primary_bc, auxiliary_pc):
    auxiliary_bc = auxiliary_euler_to_base(primary_bc, auxiliary_pc)
    recovered_pc = auxiliary_euler_to_primary(primary_bc, auxiliary_bc)
    # Compare rotations, not angles: several angle triples name the same rotation.
    assert_allclose(euler_to_matrix(recovered_pc), euler_to_matrix(auxiliary_pc), atol=1e-9)


@PROPERTY
@given(eulers, eulers)
def test_to_base_inverts_to_primary(primary_bc, auxiliary_bc):
    auxiliary_pc = auxiliary_euler_to_primary(primary_bc, auxiliary_bc)
    recovered_bc = auxiliary_euler_to_base(primary_bc, auxiliary_pc)
    assert_allclose(euler_to_matrix(recovered_bc), euler_to_matrix(auxiliary_bc), atol=1e-9)


def test_relative_rotation_hand_checked():
    # Primary turned 90 about z, auxiliary 30 further about the same axis: 30 relative to it.
    relative_euler = auxiliary_euler_to_primary([0.0, 0.0, 90.0], [0.0, 0.0, 120.0])
    assert_allclose(relative_euler, [0.0, 0.0, 30.0], atol=1e-12)
    # Primary turned 90 about x: the auxiliary's relative z turn appears about base -y.
    assert_allclose(
        euler_to_matrix(auxiliary_euler_to_base([90.0, 0.0, 0.0], [0.0, 0.0, 90.0])),
        euler_to_matrix([90.0, 0.0, 0.0]) @ euler_to_matrix([0.0, 0.0, 90.0]),
        atol=1e-12,
    )


@PROPERTY
@given(eulers, eulers, seeds)
def test_euler_conversion_agrees_with_se3_relative_pose(primary_bc, auxiliary_bc, seed):
    rng = np.random.default_rng(seed)
    T_bc_primary = make_transform(euler_to_matrix(primary_bc), rng.uniform(-1.0, 1.0, 3))
    T_bc_auxiliary = make_transform(euler_to_matrix(auxiliary_bc), rng.uniform(-1.0, 1.0, 3))
    T_pc_auxiliary = auxiliary_pose_in_primary(T_bc_primary, T_bc_auxiliary)
    auxiliary_pc = auxiliary_euler_to_primary(primary_bc, auxiliary_bc)
    assert_allclose(euler_to_matrix(auxiliary_pc), T_pc_auxiliary[:3, :3], atol=1e-9)
    T_bc_auxiliary_again = auxiliary_pose_in_base(T_bc_primary, T_pc_auxiliary)
    assert_allclose(T_bc_auxiliary_again, T_bc_auxiliary, atol=1e-12)


def test_relative_pose_hand_checked():
    # Primary at x = 1 facing +y (90 about z); auxiliary at x = 1, y = 2 with the same heading:
    # from the primary it sits 2 m straight ahead, along its own x.
    rotation = euler_to_matrix([0.0, 0.0, 90.0])
    T_bc_primary = make_transform(rotation, [1.0, 0.0, 0.0])
    T_bc_auxiliary = make_transform(rotation, [1.0, 2.0, 0.0])
    T_pc_auxiliary = auxiliary_pose_in_primary(T_bc_primary, T_bc_auxiliary)
    assert_allclose(T_pc_auxiliary, make_transform(np.eye(3), [2.0, 0.0, 0.0]), atol=1e-12)


def test_offsets_are_auxiliary_minus_primary_per_view():
    primary = np.array([[10.0, 20.0], [30.0, 40.0], [5.0, 5.0]])  # V = 3 views
    auxiliary = np.array([[12.0, 19.0], [30.0, 45.0], [0.0, 5.0]])
    expected = [[2.0, -1.0], [0.0, 5.0], [-5.0, 0.0]]
    assert_array_equal(offsets_from_points(primary, auxiliary), expected)


@PROPERTY
@given(seeds)
def test_offsets_round_trip(seed):
    rng = np.random.default_rng(seed)
    primary, auxiliary = rng.uniform(0.0, 224.0, size=(2, 4, 3, 2))  # batch 4, V = 3 views
    offsets = offsets_from_points(primary, auxiliary)
    assert_allclose(points_from_offsets(primary, offsets), auxiliary, atol=1e-12)


def test_offsets_need_two_dimensional_points():
    with pytest.raises(ValueError, match="primary_points_2d"):
        offsets_from_points(np.zeros((3, 3)), np.zeros((3, 2)))


def test_torch_matches_numpy():
    torch = pytest.importorskip("torch")
    rng = np.random.default_rng(0)
    primary_bc, auxiliary_pc = rng.uniform(-360.0, 360.0, size=(2, 16, 3))
    expected = auxiliary_euler_to_base(primary_bc, auxiliary_pc)
    actual = auxiliary_euler_to_base(torch.from_numpy(primary_bc), torch.from_numpy(auxiliary_pc))
    assert_allclose(euler_to_matrix(actual).numpy(), euler_to_matrix(expected), atol=1e-12)
    points = rng.uniform(0.0, 224.0, size=(16, 3, 2))
    offsets = offsets_from_points(torch.from_numpy(points), torch.from_numpy(points[::-1].copy()))
    assert isinstance(offsets, torch.Tensor)


MIRROR = np.diag([1.0, -1.0, 1.0])


@PROPERTY
@given(eulers)
def test_the_mirrored_rotation_is_m_r_m_and_its_own_inverse(euler):
    mirrored = mirrored_euler(euler)
    assert_allclose(euler_to_matrix(mirrored), MIRROR @ euler_to_matrix(euler) @ MIRROR, atol=1e-9)
    assert_allclose(euler_to_matrix(mirrored_euler(mirrored)), euler_to_matrix(euler), atol=1e-9)


def test_mirrored_where_mirrors_only_the_rows_asked_for_and_undoes_itself():
    import torch

    rng = np.random.default_rng(4)
    offsets, euler = rng.normal(size=(3, 2, 2)), rng.uniform(0, 360, size=(3, 3))
    signs = np.array([[-1.0, 1.0], [1.0, 1.0]])  # a view whose u runs along y, and one that shows no y
    rows = np.array([True, False, True])
    mirrored_offsets, mirrored = mirrored_where(rows, offsets, euler, signs)
    assert_array_equal(mirrored_offsets[1], offsets[1])
    assert_array_equal(mirrored[1], euler[1])
    assert_array_equal(mirrored_offsets[0], offsets[0] * signs)
    assert_allclose(euler_to_matrix(mirrored[2]), MIRROR @ euler_to_matrix(euler[2]) @ MIRROR, atol=1e-9)
    back_offsets, back = mirrored_where(rows, mirrored_offsets, mirrored, signs)
    assert_allclose(back_offsets, offsets)
    assert_allclose(euler_to_matrix(back), euler_to_matrix(euler), atol=1e-9)
    # The same on tensors, the model's kind.
    as_tensors = mirrored_where(torch.as_tensor(rows), torch.as_tensor(offsets), torch.as_tensor(euler),
                                torch.as_tensor(signs))
    assert_allclose(as_tensors[0].numpy(), mirrored_offsets)
    assert_allclose(as_tensors[1].numpy(), mirrored)
    with pytest.raises(ValueError, match="offsets must have shape"):
        mirrored_where(rows, offsets[:, :1], euler, signs)
