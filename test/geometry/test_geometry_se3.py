"""Homogeneous transforms: construction, inversion, composition, application and poses."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal

from pa_bicoop_ros.geometry.rotations import euler_to_matrix, quaternion_to_matrix
from pa_bicoop_ros.geometry.se3 import (
    apply,
    compose,
    invert,
    make_transform,
    pose_from_transform,
    relative,
    transform_from_pose,
)

PROPERTY = settings(max_examples=200, deadline=None)
seeds = st.integers(0, 2**32 - 1)


def random_transforms(seed, count=None):
    """Uniformly random rotations with translations of up to a few metres."""
    rng = np.random.default_rng(seed)
    shape = () if count is None else (count,)
    rotation = quaternion_to_matrix(rng.normal(size=shape + (4,)))
    return make_transform(rotation, rng.uniform(-3.0, 3.0, size=shape + (3,)))


def test_make_transform_layout():
    rotation = euler_to_matrix([0.0, 0.0, 90.0])
    transform = make_transform(rotation, [1.0, 2.0, 3.0])
    expected = np.array(
        [[0.0, -1.0, 0.0, 1.0], [1.0, 0.0, 0.0, 2.0], [0.0, 0.0, 1.0, 3.0], [0.0, 0.0, 0.0, 1.0]]
    )
    assert_allclose(transform, expected, atol=1e-15)


def test_make_transform_broadcasts_one_rotation_over_translations():
    transform = make_transform(np.eye(3), np.arange(6.0).reshape(2, 3))
    assert transform.shape == (2, 4, 4)
    assert_array_equal(transform[:, :3, 3], np.arange(6.0).reshape(2, 3))
    assert_array_equal(transform[:, :3, :3], np.broadcast_to(np.eye(3), (2, 3, 3)))


@PROPERTY
@given(seeds)
def test_inverse_undoes_transform(seed):
    transform = random_transforms(seed)
    assert_allclose(invert(transform) @ transform, np.eye(4), atol=1e-12)
    assert_allclose(transform @ invert(transform), np.eye(4), atol=1e-12)


@PROPERTY
@given(seeds)
def test_compose_is_left_to_right_and_associative(seed):
    a, b, c = random_transforms(seed, count=3)
    assert_allclose(compose(a, b), a @ b, atol=1e-15)
    assert_allclose(compose(compose(a, b), c), compose(a, compose(b, c)), atol=1e-12)
    assert_allclose(compose(a, b, c), a @ b @ c, atol=1e-12)


def test_compose_of_nothing_is_rejected():
    with pytest.raises(ValueError):
        compose()


@PROPERTY
@given(seeds)
def test_apply_matches_homogeneous_multiplication(seed):
    transform = random_transforms(seed)
    points = np.random.default_rng(seed).normal(size=(7, 3))
    homogeneous = np.concatenate([points, np.ones((7, 1))], axis=-1)
    expected = (transform @ homogeneous.T).T[:, :3]
    assert_allclose(apply(transform, points), expected, atol=1e-12)


def test_apply_hand_checked():
    # A quarter turn about z then a shift by (1, 0, 0): (1, 0, 0) -> (1, 1, 0).
    transform = make_transform(euler_to_matrix([0.0, 0.0, 90.0]), [1.0, 0.0, 0.0])
    points = [[1.0, 0.0, 0.0], [0.0, 0.0, 2.0]]
    assert_allclose(apply(transform, points), [[1.0, 1.0, 0.0], [1.0, 0.0, 2.0]], atol=1e-15)


def test_apply_batches_transforms_over_their_own_points():
    transforms = random_transforms(0, count=4)
    points = np.random.default_rng(1).normal(size=(4, 5, 3))
    batched = apply(transforms, points)
    for index in range(4):
        assert_allclose(batched[index], apply(transforms[index], points[index]), atol=1e-15)


def test_apply_needs_a_points_axis():
    with pytest.raises(ValueError, match="N, 3"):
        apply(np.eye(4), np.zeros(3))


@PROPERTY
@given(seeds)
def test_pose_round_trip(seed):
    transform = random_transforms(seed)
    position, quaternion = pose_from_transform(transform)
    assert quaternion[3] >= 0
    assert_allclose(transform_from_pose(position, quaternion), transform, atol=1e-12)


def test_pose_from_transform_hand_checked():
    half = np.sqrt(0.5)
    transform = transform_from_pose([0.5, -1.0, 2.0], [0.0, 0.0, half, half])
    assert_allclose(transform[:3, :3], euler_to_matrix([0.0, 0.0, 90.0]), atol=1e-15)
    position, quaternion = pose_from_transform(transform)
    assert_allclose(position, [0.5, -1.0, 2.0])
    assert_allclose(quaternion, [0.0, 0.0, half, half], atol=1e-15)


@PROPERTY
@given(seeds)
def test_relative_expresses_b_in_a(seed):
    T_world_a, T_world_b = random_transforms(seed, count=2)
    T_a_b = relative(T_world_a, T_world_b)
    assert_allclose(compose(T_world_a, T_a_b), T_world_b, atol=1e-12)
    assert_allclose(relative(T_world_a, T_world_a), np.eye(4), atol=1e-12)


def test_relative_hand_checked():
    # Frame a is 1 m along world x; frame b is 3 m along world x and turned a quarter about z.
    T_world_a = make_transform(np.eye(3), [1.0, 0.0, 0.0])
    T_world_b = make_transform(euler_to_matrix([0.0, 0.0, 90.0]), [3.0, 0.0, 0.0])
    expected = make_transform(euler_to_matrix([0.0, 0.0, 90.0]), [2.0, 0.0, 0.0])
    assert_allclose(relative(T_world_a, T_world_b), expected, atol=1e-15)


def test_wrong_shape_is_rejected():
    with pytest.raises(ValueError, match="transform"):
        invert(np.eye(3))


def test_torch_matches_numpy_and_keeps_float32():
    torch = pytest.importorskip("torch")
    transforms = random_transforms(3, count=5)
    points = np.random.default_rng(4).normal(size=(5, 6, 3))
    torch_transforms, torch_points = torch.from_numpy(transforms), torch.from_numpy(points)
    assert_allclose(invert(torch_transforms).numpy(), invert(transforms), atol=1e-15)
    assert_allclose(
        apply(torch_transforms, torch_points).numpy(), apply(transforms, points), atol=1e-15
    )
    assert_allclose(
        relative(torch_transforms[0], torch_transforms).numpy(),
        relative(transforms[0], transforms),
        atol=1e-15,
    )
    position, quaternion = pose_from_transform(torch_transforms)
    assert_allclose(transform_from_pose(position, quaternion).numpy(), transforms, atol=1e-12)
    assert apply(torch_transforms.float(), torch_points.float()).dtype == torch.float32
    assert invert(torch_transforms.float()).dtype == torch.float32


def test_numpy_transform_applies_to_torch_points():
    torch = pytest.importorskip("torch")
    result = apply(random_transforms(5), torch.zeros(2, 3))
    assert isinstance(result, torch.Tensor)
