"""Pinhole camera: projection, back-projection and depth image -> cell-frame point cloud."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal

from pa_bicoop_ros.geometry.camera import PinholeIntrinsics, backproject, depth_to_points, project
from pa_bicoop_ros.geometry.rotations import euler_to_matrix
from pa_bicoop_ros.geometry.se3 import make_transform

PROPERTY = settings(max_examples=200, deadline=None)

# A 4 x 3 (width x height) toy camera, small enough to check every pixel by hand.
TOY = PinholeIntrinsics(fx=2.0, fy=2.0, cx=1.5, cy=1.0, width=4, height=3)
REALSENSE_LIKE = PinholeIntrinsics(fx=615.0, fy=615.5, cx=320.2, cy=239.7, width=640, height=480)

# Optical frame looking straight down from (1, 2, 3): Rz(90) @ Rx(180), (x, y, z) -> (y, x, -z).
T_CELL_TOY_CAMERA = make_transform(euler_to_matrix([180.0, 0.0, 90.0]), [1.0, 2.0, 3.0])

TOY_DEPTH = np.array(
    [
        [1.0, 0.0, 2.0, np.nan],
        [np.inf, 4.0, 1.0, 10.0],
        [0.5, -1.0, 2.0, 1.0],
    ]
)
# Kept with min_depth=0.6, max_depth=5: (row, column, depth), in row-major order.
TOY_KEPT = [(0, 0, 1.0), (0, 2, 2.0), (1, 1, 4.0), (1, 2, 1.0), (2, 2, 2.0), (2, 3, 1.0)]
# x = (u - 1.5) / 2 * d, y = (v - 1) / 2 * d, z = d, then (x, y, z) -> (y + 1, x + 2, 3 - z).
TOY_CELL_POINTS = [
    [0.5, 1.25, 2.0],  # camera (-0.75, -0.5, 1)
    [0.0, 2.5, 1.0],  # camera (0.5, -1, 2)
    [1.0, 1.0, -1.0],  # camera (-1, 0, 4)
    [1.0, 2.25, 2.0],  # camera (0.25, 0, 1)
    [2.0, 2.5, 1.0],  # camera (0.5, 1, 2)
    [1.5, 2.75, 2.0],  # camera (0.75, 0.5, 1)
]


def toy_rgb():
    rows, columns = np.meshgrid(np.arange(3), np.arange(4), indexing="ij")
    return np.stack([rows, columns, np.full_like(rows, 7)], axis=-1).astype(np.uint8)


def test_project_hand_checked():
    uv, depth = project(TOY, np.array([[0.5, -1.0, 2.0], [0.0, 0.0, 3.0]]))
    assert_allclose(uv, [[2.0, 0.0], [1.5, 1.0]])
    assert_allclose(depth, [2.0, 3.0])


def test_optical_frame_axes():
    # x right -> u grows, y down -> v grows.
    points = np.array([[0.0, 0.0, 1.0], [0.1, 0.0, 1.0], [0.0, 0.1, 1.0]])
    centre, right, down = project(TOY, points).uv
    assert right[0] > centre[0] and right[1] == centre[1]
    assert down[1] > centre[1] and down[0] == centre[0]


@PROPERTY
@given(
    st.floats(0.0, 639.0), st.floats(0.0, 479.0), st.floats(0.05, 10.0),
)
def test_project_inverts_backproject(u, v, depth):
    point = backproject(REALSENSE_LIKE, np.array([u, v]), np.array(depth))
    uv, projected_depth = project(REALSENSE_LIKE, point)
    assert_allclose(uv, [u, v], atol=1e-9)
    assert projected_depth == pytest.approx(depth)


def test_backproject_inverts_project_in_batches():
    points = np.random.default_rng(0).uniform([-1.0, -1.0, 0.2], [1.0, 1.0, 5.0], size=(2, 5, 3))
    uv, depth = project(REALSENSE_LIKE, points)
    assert uv.shape == (2, 5, 2) and depth.shape == (2, 5)
    assert_allclose(backproject(REALSENSE_LIKE, uv, depth), points, atol=1e-12)


def test_depth_to_points_hand_checked():
    cloud = depth_to_points(
        TOY_DEPTH, TOY, T_CELL_TOY_CAMERA, min_depth=0.6, max_depth=5.0, rgb=toy_rgb()
    )
    assert_allclose(cloud.points, TOY_CELL_POINTS, atol=1e-12)
    expected_colors = [[row, column, 7] for row, column, _ in TOY_KEPT]
    assert_array_equal(cloud.colors, expected_colors)
    assert cloud.colors.dtype == np.uint8
    expected_mask = np.zeros((3, 4), dtype=bool)
    for row, column, _ in TOY_KEPT:
        expected_mask[row, column] = True
    assert_array_equal(cloud.valid_mask, expected_mask)


def test_depth_to_points_default_range_drops_only_invalid_depths():
    cloud = depth_to_points(TOY_DEPTH, TOY, np.eye(4))
    # Everything finite and positive survives: all but 0, NaN, inf and -1.
    assert cloud.valid_mask.sum() == 8
    assert cloud.colors is None
    assert np.isfinite(cloud.points).all()
    assert_allclose(cloud.points[:, 2], TOY_DEPTH[cloud.valid_mask])


def test_depth_to_points_with_nothing_valid_is_empty():
    cloud = depth_to_points(np.zeros((3, 4)), TOY, np.eye(4), rgb=toy_rgb())
    assert cloud.points.shape == (0, 3)
    assert cloud.colors.shape == (0, 3)


@pytest.mark.parametrize("shape", [(4, 3), (3, 4, 1), (3,)])
def test_depth_shape_must_match_intrinsics(shape):
    with pytest.raises(ValueError, match="intrinsics expect"):
        depth_to_points(np.ones(shape), TOY, np.eye(4))


def test_rgb_shape_must_match_depth():
    with pytest.raises(ValueError, match="rgb"):
        depth_to_points(np.ones((3, 4)), TOY, np.eye(4), rgb=np.zeros((3, 4)))


def test_inverted_depth_range_is_rejected():
    with pytest.raises(ValueError, match="min_depth"):
        depth_to_points(np.ones((3, 4)), TOY, np.eye(4), min_depth=2.0, max_depth=1.0)


def test_intrinsics_validate():
    with pytest.raises(ValueError):
        PinholeIntrinsics(fx=0.0, fy=1.0, cx=0.0, cy=0.0, width=4, height=3)
    with pytest.raises(ValueError):
        PinholeIntrinsics(fx=1.0, fy=1.0, cx=math.nan, cy=0.0, width=4, height=3)


def test_torch_depth_to_points_matches_numpy_and_keeps_float32():
    torch = pytest.importorskip("torch")
    rgb = toy_rgb()
    depth = torch.from_numpy(TOY_DEPTH).float()
    cloud = depth_to_points(depth, TOY, T_CELL_TOY_CAMERA, 0.6, 5.0, rgb=torch.from_numpy(rgb))
    assert cloud.points.dtype == torch.float32
    assert_allclose(cloud.points.numpy(), TOY_CELL_POINTS, atol=1e-6)
    assert_array_equal(cloud.colors.numpy(), [[row, column, 7] for row, column, _ in TOY_KEPT])


def test_torch_project_matches_numpy_and_has_gradients():
    torch = pytest.importorskip("torch")
    points = np.random.default_rng(1).uniform([-1.0, -1.0, 0.2], [1.0, 1.0, 5.0], size=(8, 3))
    points_tensor = torch.tensor(points, requires_grad=True)
    uv, depth = project(REALSENSE_LIKE, points_tensor)
    assert_allclose(uv.detach().numpy(), project(REALSENSE_LIKE, points).uv, atol=1e-12)
    (uv.sum() + depth.sum()).backward()
    assert torch.isfinite(points_tensor.grad).all() and points_tensor.grad.abs().sum() > 0
    assert project(REALSENSE_LIKE, points_tensor.detach().float()).uv.dtype == torch.float32


def test_torch_backproject_has_gradients_through_depth():
    torch = pytest.importorskip("torch")
    depth = torch.tensor([1.0, 2.0], requires_grad=True)
    backproject(TOY, torch.tensor([[0.0, 0.0], [3.0, 2.0]]), depth).sum().backward()
    assert depth.grad.abs().sum() > 0
