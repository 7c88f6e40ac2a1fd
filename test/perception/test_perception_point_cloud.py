"""RGB-D frames -> fused, cropped, subsampled cell-frame cloud; padding into batches."""

import functools
import math

import numpy as np
import pytest
import torch
from numpy.testing import assert_allclose, assert_array_equal

from pa_bicoop_ros.cell import WorkspaceBounds, load_cell
from pa_bicoop_ros.geometry.camera import PinholeIntrinsics, depth_to_points, project
from pa_bicoop_ros.geometry.rotations import euler_to_matrix
from pa_bicoop_ros.geometry.se3 import apply, invert, make_transform
from pa_bicoop_ros.perception import (
    CameraFrame,
    batch_point_clouds,
    fuse_point_cloud,
    lifting_stride,
    strided_intrinsics,
)
from pa_bicoop_ros.perception.synthetic_depth import plane_depth_image

CELL = load_cell()
CAMERA = CELL.cameras["front"]  # 1280 x 720, at (0.72, 0, 0.46) looking back and down at the arms
# A small camera straight above the table, for multi-camera fusion: Rx(180) looks down the -z axis.
# At 0.9 m above the plane z = 0.1 its 80 x 60 pixels see 0.45 x 0.34 m, all inside the workspace.
OVERHEAD = PinholeIntrinsics(fx=160.0, fy=160.0, cx=39.5, cy=29.5, width=80, height=60)
T_CELL_OVERHEAD = make_transform(euler_to_matrix([180.0, 0.0, 0.0]), [0.18, 0.0, 1.0])


def pixel_coded_rgb(intrinsics):
    """Colour (row % 256, column % 256, 7): tells which pixel a point came from."""
    rows, columns = np.mgrid[0 : intrinsics.height, 0 : intrinsics.width]
    return np.stack([rows % 256, columns % 256, np.full_like(rows, 7)], -1).astype(np.uint8)


def plane_frame(height_m, intrinsics, T_cell_camera):
    depth = plane_depth_image(intrinsics, T_cell_camera, height_m)
    return CameraFrame(pixel_coded_rgb(intrinsics), depth, intrinsics, T_cell_camera, CAMERA.depth_range)


@functools.cache  # frames are read-only here, and a 1280x720 plane costs a noticeable moment
def table_frame(height_m):
    """The default front camera looking at the table plane z = height_m."""
    return plane_frame(height_m, CAMERA.intrinsics, CAMERA.pose_in_cell)


def reference_cloud(frame, workspace, stride=1):
    """The same cloud the slow, obvious way: lift everything in numpy, then crop."""
    cloud = depth_to_points(
        frame.depth_m[::stride, ::stride].astype(np.float64),
        strided_intrinsics(frame.intrinsics, stride),
        frame.T_cell_camera,
        *frame.depth_range,
        rgb=frame.rgb[::stride, ::stride],
    )
    inside = workspace.contains(cloud.points)
    return cloud.points[inside], cloud.colors[inside] / 255.0


def test_table_plane_lands_at_its_height_cropped_to_the_workspace():
    frame = table_frame(0.1)
    points, colors = fuse_point_cloud([frame], CELL.workspace, stride=2)
    assert points.dtype == colors.dtype == np.float32
    assert len(points) > 50_000
    assert_allclose(points[:, 2], 0.1, atol=1e-5)
    assert np.all(CELL.workspace.contains(points))
    # The table reaches past the workspace on every side: cropping must have cut it at the bounds
    # (to within the samples' spacing, a few millimetres at the far edge seen at a grazing angle).
    for axis in (0, 1):
        assert points[:, axis].min() == pytest.approx(CELL.workspace.minimum[axis], abs=6e-3)
        assert points[:, axis].max() == pytest.approx(CELL.workspace.maximum[axis], abs=6e-3)
    expected_points, expected_colors = reference_cloud(frame, CELL.workspace, stride=2)
    assert_allclose(points, expected_points, atol=1e-5)
    assert_allclose(colors, expected_colors)


def test_colours_stay_registered_to_their_pixels():
    frame = table_frame(0.0)
    points, colors = fuse_point_cloud([frame], CELL.workspace, stride=3)
    uv = project(frame.intrinsics, apply(invert(frame.T_cell_camera), points.astype(np.float64))).uv
    columns, rows = np.round(uv).astype(int).T
    assert_array_equal(colors[:, 0] * 255, rows % 256)
    assert_array_equal(colors[:, 1] * 255, columns % 256)
    assert np.all(rows % 3 == 0) and np.all(columns % 3 == 0)  # only every third row and column


def test_stride_lifts_the_sub_image_exactly():
    frame = table_frame(0.05)
    points, _ = fuse_point_cloud([frame], CELL.workspace, stride=4)
    expected_points, _ = reference_cloud(frame, CELL.workspace, stride=4)
    assert_allclose(points, expected_points, atol=1e-5)
    denser, _ = fuse_point_cloud([frame], CELL.workspace, stride=2)
    assert abs(len(points) * 4 / len(denser) - 1) < 0.02


def test_strided_intrinsics_keep_pixel_centres():
    sub = strided_intrinsics(PinholeIntrinsics(fx=900, fy=800, cx=640, cy=360, width=1280, height=721), 4)
    assert (sub.fx, sub.fy, sub.cx, sub.cy, sub.width, sub.height) == (225, 200, 160, 90, 320, 181)


def test_lifting_stride_for_the_default_cell():
    # Farthest workspace corner from the camera: (-0.12, +-0.36, -0.02), sqrt(0.84^2 + 0.36^2 + 0.48^2) m.
    farthest = math.sqrt(0.84**2 + 0.36**2 + 0.48**2)
    for size, expected in ((64, 8), (128, 4), (220, 2)):
        voxel = 0.6 / size  # the smallest side of the box over the image
        assert int(voxel * 910 / farthest) == expected
        assert lifting_stride(CAMERA.intrinsics, CAMERA.pose_in_cell, CELL.workspace, voxel) == expected
    assert lifting_stride(CAMERA.intrinsics, CAMERA.pose_in_cell, CELL.workspace, 1e-6) == 1


def test_depth_outside_the_range_and_missing_depth_are_dropped():
    depth = plane_depth_image(OVERHEAD, T_CELL_OVERHEAD, 0.1)  # 0.9 m below the camera everywhere
    depth[:10] = 0.0  # no return
    depth[10:20] = np.nan
    rgb = pixel_coded_rgb(OVERHEAD)
    frame = CameraFrame(rgb, depth, OVERHEAD, T_CELL_OVERHEAD, depth_range=(0.1, 2.0))
    points, colors = fuse_point_cloud([frame], CELL.workspace)
    assert len(points) == 40 * 80 and np.all(colors[:, 0] * 255 >= 20)
    too_near = CameraFrame(rgb, depth, OVERHEAD, T_CELL_OVERHEAD, depth_range=(0.1, 0.8))
    assert len(fuse_point_cloud([too_near], CELL.workspace)[0]) == 0


def test_two_cameras_fuse_in_order():
    front, overhead = table_frame(0.1), plane_frame(0.1, OVERHEAD, T_CELL_OVERHEAD)
    front_points, _ = fuse_point_cloud([front], CELL.workspace, stride=4)
    overhead_points, _ = fuse_point_cloud([overhead], CELL.workspace, stride=4)
    both, _ = fuse_point_cloud([front, overhead], CELL.workspace, stride=4)
    assert_array_equal(both, np.concatenate([front_points, overhead_points]))


def test_random_subsampling_is_seeded_and_a_subset():
    frame = table_frame(0.1)
    full, full_colors = fuse_point_cloud([frame], CELL.workspace, stride=8)
    points, colors = fuse_point_cloud([frame], CELL.workspace, max_points=500, stride=8, seed=7)
    again, _ = fuse_point_cloud([frame], CELL.workspace, max_points=500, stride=8, seed=7)
    other, _ = fuse_point_cloud([frame], CELL.workspace, max_points=500, stride=8, seed=8)
    assert points.shape == (500, 3)
    assert_array_equal(points, again)
    assert not np.array_equal(points, other)
    # A subset in the original order: each kept point is a row of the full cloud, colour included.
    rows = {tuple(row): index for index, row in enumerate(np.concatenate([full, full_colors], 1).tolist())}
    indices = [rows[tuple(row)] for row in np.concatenate([points, colors], 1).tolist()]
    assert indices == sorted(indices)
    # Asking for more points than there are keeps them all.
    assert len(fuse_point_cloud([frame], CELL.workspace, max_points=10**7, stride=8)[0]) == len(full)


def test_a_workspace_the_camera_cannot_see_gives_an_empty_cloud():
    behind = WorkspaceBounds(minimum=np.array([2.0, -0.1, 0.0]), maximum=np.array([2.2, 0.1, 0.2]))
    points, colors = fuse_point_cloud([table_frame(0.1)], behind)
    assert points.shape == colors.shape == (0, 3)


def test_frame_and_fusion_errors_name_the_problem():
    frame = plane_frame(0.1, OVERHEAD, T_CELL_OVERHEAD)
    with pytest.raises(ValueError, match=r"rgb must be uint8 \(60, 80, 3\)"):
        CameraFrame(frame.rgb.astype(np.float32), frame.depth_m, OVERHEAD, T_CELL_OVERHEAD)
    with pytest.raises(ValueError, match="depth_m must be floating"):
        CameraFrame(frame.rgb, (frame.depth_m * 1000).astype(np.uint16), OVERHEAD, T_CELL_OVERHEAD)
    with pytest.raises(ValueError, match="T_cell_camera must be a finite 4x4"):
        CameraFrame(frame.rgb, frame.depth_m, OVERHEAD, np.eye(3))
    with pytest.raises(ValueError, match="depth_range"):
        CameraFrame(frame.rgb, frame.depth_m, OVERHEAD, T_CELL_OVERHEAD, depth_range=(2.0, 1.0))
    with pytest.raises(ValueError, match="at least one camera frame"):
        fuse_point_cloud([], CELL.workspace)
    with pytest.raises(ValueError, match="stride"):
        fuse_point_cloud([frame], CELL.workspace, stride=0)


def test_batching_pads_to_the_longest_with_a_mask():
    first = np.arange(6, dtype=np.float32).reshape(2, 3), np.full((2, 3), 0.5, dtype=np.float32)
    second = torch.ones(4, 3), torch.zeros(4, 3)
    empty = np.zeros((0, 3)), np.zeros((0, 3))
    points, colors, valid = batch_point_clouds([first, second, empty])
    assert points.shape == colors.shape == (3, 4, 3) and points.dtype == torch.float32
    assert valid.tolist() == [[True, True, False, False], [True] * 4, [False] * 4]
    assert torch.equal(points[0, :2], torch.from_numpy(first[0]))
    assert torch.all(points[0, 2:] == 0) and torch.all(colors[0, 2:] == 0) and torch.all(points[2] == 0)
    assert torch.equal(points[1], second[0])
    with pytest.raises(ValueError, match=r"cloud 1: points and colors must both be \(N, 3\)"):
        batch_point_clouds([first, (np.zeros((3, 3)), np.zeros((2, 3)))])
    with pytest.raises(ValueError, match="at least one cloud"):
        batch_point_clouds([])
