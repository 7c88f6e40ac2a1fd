"""RGB-D frames of calibrated cameras -> one coloured point cloud in the cell frame, and batching.

Fusion lifts every camera's depth image with geometry.camera.depth_to_points, keeps the points
inside the workspace bounds and, when asked, thins the cloud in two deterministic ways:

* ``stride``: only every stride-th row and column of each image is lifted (with the intrinsics of
  that sub-grid). The cheap one, applied before lifting; :func:`lifting_stride` picks the largest
  stride that still puts a sample in every voxel the renderer draws.
* ``max_points``: a uniform random subset of the fused cloud, drawn from a seeded generator, so
  the same frames and seed always give the same cloud. Kept points stay in their original order.

Clouds are numpy arrays; :func:`batch_point_clouds` pads them into the torch tensors the renderer
(perception.virtual_views) takes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from pa_bicoop_ros.cell import CameraConfig, WorkspaceBounds
from pa_bicoop_ros.geometry.camera import PinholeIntrinsics, depth_to_points
from pa_bicoop_ros.geometry.se3 import apply, invert

# The point budget of a cloud, in training samples (the dataset builder) and at inference (the
# policy) alike: the renderer sees clouds as dense as those it was trained on. It fills the shipped
# configs' views (96 px over the workspace box) from one 320 x 180 camera.
CLOUD_POINTS = 16384


@dataclass(frozen=True, eq=False)
class CameraFrame:
    """One registered RGB-D frame of a calibrated camera.

    ``rgb`` (H, W, 3) uint8 registered to ``depth_m`` (H, W) floating, metres, 0 or NaN where the
    sensor saw nothing; ``T_cell_camera`` (4, 4) is the optical frame's pose in the cell frame.
    Depth outside ``depth_range`` (near, far) is dropped.
    """

    rgb: np.ndarray
    depth_m: np.ndarray
    intrinsics: PinholeIntrinsics
    T_cell_camera: np.ndarray
    depth_range: tuple[float, float] = (0.0, math.inf)

    def __post_init__(self) -> None:
        image_shape = (self.intrinsics.height, self.intrinsics.width)
        rgb, depth = np.asarray(self.rgb), np.asarray(self.depth_m)
        if rgb.shape != image_shape + (3,) or rgb.dtype != np.uint8:
            raise ValueError(f"rgb must be uint8 {image_shape + (3,)}, got {rgb.dtype} {rgb.shape}")
        if depth.shape != image_shape or not np.issubdtype(depth.dtype, np.floating):
            raise ValueError(
                f"depth_m must be floating {image_shape} metres, got {depth.dtype} {depth.shape}"
            )
        pose = np.asarray(self.T_cell_camera, dtype=np.float64)
        if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
            raise ValueError(f"T_cell_camera must be a finite 4x4 transform, got shape {pose.shape}")
        near, far = self.depth_range
        if not 0 <= near < far:
            raise ValueError(f"depth_range must satisfy 0 <= near < far, got {self.depth_range}")
        object.__setattr__(self, "rgb", rgb)
        object.__setattr__(self, "depth_m", depth)
        object.__setattr__(self, "T_cell_camera", pose)

    @classmethod
    def from_camera(cls, camera: CameraConfig, rgb: np.ndarray, depth_m: np.ndarray) -> CameraFrame:
        """A frame of one of the cell's cameras: intrinsics, pose and depth range from the cell file."""
        return cls(rgb, depth_m, camera.intrinsics, camera.pose_in_cell, camera.depth_range)


def strided_intrinsics(intrinsics: PinholeIntrinsics, stride: int) -> PinholeIntrinsics:
    """Intrinsics of the sub-image ``image[::stride, ::stride]``.

    Pixel centres sit at integers, so sub-image pixel j is full-image pixel stride * j.
    """
    return PinholeIntrinsics(
        fx=intrinsics.fx / stride,
        fy=intrinsics.fy / stride,
        cx=intrinsics.cx / stride,
        cy=intrinsics.cy / stride,
        width=len(range(0, intrinsics.width, stride)),
        height=len(range(0, intrinsics.height, stride)),
    )


def lifting_stride(
    intrinsics: PinholeIntrinsics,
    T_cell_camera: np.ndarray,
    workspace: WorkspaceBounds,
    voxel_size_m: float,
) -> int:
    """The largest image stride whose samples are still no farther apart than one voxel.

    A pixel at distance d spans d / f metres; the farthest workspace corner bounds d, so at that
    stride every surface facing the camera inside the workspace keeps a sample per voxel.
    """
    if not voxel_size_m > 0:
        raise ValueError(f"voxel_size_m must be positive, got {voxel_size_m}")
    corners_camera = apply(invert(np.asarray(T_cell_camera, dtype=np.float64)), _box_corners(workspace))
    farthest = np.linalg.norm(corners_camera, axis=-1).max()
    focal = min(intrinsics.fx, intrinsics.fy)
    return max(1, int(voxel_size_m * focal / farthest))


def fuse_point_cloud(
    frames: Sequence[CameraFrame],
    workspace: WorkspaceBounds,
    max_points: int | None = None,
    stride: int = 1,
    seed: int | np.random.Generator = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Fuse frames into (points (N, 3) float32 in the cell frame, colors (N, 3) float32 in [0, 1]).

    Points are cropped to ``workspace`` (boundary included); see the module docstring for
    ``stride`` and ``max_points``. ``seed`` is the subsampling generator or its seed.
    Points keep the frames' order, and each frame's row-major pixel order.
    """
    if not frames:
        raise ValueError("fuse_point_cloud needs at least one camera frame")
    if isinstance(stride, bool) or not isinstance(stride, int) or stride < 1:
        raise ValueError(f"stride must be an integer >= 1, got {stride!r}")
    if max_points is not None and max_points < 1:
        raise ValueError(f"max_points must be positive or None, got {max_points}")
    lifted = [_lift_into_workspace(frame, workspace, stride) for frame in frames]
    total = sum(len(frame.inside) for frame in lifted)
    if max_points is not None and total > max_points:
        generator = np.random.default_rng(seed)
        chosen = torch.from_numpy(np.sort(generator.choice(total, max_points, replace=False)))
    else:
        chosen = torch.arange(total)
    # Gather points and colours only for the chosen points, frame by frame.
    points, colors, start = [], [], 0
    for frame in lifted:
        end = start + len(frame.inside)
        picked = frame.inside[chosen[(chosen >= start) & (chosen < end)] - start]
        points.append(frame.points[picked])
        colors.append(frame.rgb[frame.pixel[picked]])
        start = end
    return torch.cat(points).numpy(), (torch.cat(colors).float() / 255).numpy()


@dataclass(frozen=True)
class _LiftedFrame:
    """One frame's lifted cloud, before anything is gathered for the points that are kept."""

    points: torch.Tensor  # (P, 3) float32, the frame's valid pixels lifted into the cell frame
    inside: torch.Tensor  # (M,) indices of the points inside the workspace
    pixel: torch.Tensor  # (P,) each point's pixel in the flattened strided image
    rgb: torch.Tensor  # (pixels, 3) uint8, the strided colour image flattened


def _lift_into_workspace(frame: CameraFrame, workspace: WorkspaceBounds, stride: int) -> _LiftedFrame:
    # torch for the lift: its multi-threaded element-wise kernels measured faster than numpy here.
    rgb = torch.from_numpy(np.ascontiguousarray(frame.rgb[::stride, ::stride])).reshape(-1, 3)
    near, far = _depth_range_of_workspace(frame, workspace)
    if near > far:  # the box lies wholly outside what this camera measures
        nothing = torch.empty(0, dtype=torch.long)
        return _LiftedFrame(torch.empty(0, 3), nothing, nothing, rgb)
    cloud = depth_to_points(
        torch.from_numpy(np.ascontiguousarray(frame.depth_m[::stride, ::stride])).float(),
        strided_intrinsics(frame.intrinsics, stride),
        torch.as_tensor(frame.T_cell_camera, dtype=torch.float32),
        min_depth=near,
        max_depth=far,
    )
    # Per-axis comparisons: much faster than reducing (P, 3) booleans over their short last axis.
    x, y, z = cloud.points.unbind(-1)
    (x_min, y_min, z_min), (x_max, y_max, z_max) = workspace.minimum.tolist(), workspace.maximum.tolist()
    inside = (x >= x_min) & (x <= x_max) & (y >= y_min) & (y <= y_max) & (z >= z_min) & (z <= z_max)
    pixel = cloud.valid_mask.reshape(-1).nonzero().squeeze(1)
    return _LiftedFrame(cloud.points, inside.nonzero().squeeze(1), pixel, rgb)


def _depth_range_of_workspace(frame: CameraFrame, workspace: WorkspaceBounds) -> tuple[float, float]:
    """The frame's depth range narrowed to the depths the workspace box spans in its camera.

    Depth is linear in the point, so over the box it peaks at corners: pixels outside
    [nearest corner, farthest corner] cannot be in the box and are not lifted at all.
    """
    corners_depth = apply(invert(frame.T_cell_camera), _box_corners(workspace))[:, 2]
    near, far = frame.depth_range
    return max(near, float(corners_depth.min())), min(far, float(corners_depth.max()))


def _box_corners(workspace: WorkspaceBounds) -> np.ndarray:
    """The eight corners (8, 3) of the workspace box."""
    axes = zip(workspace.minimum, workspace.maximum)
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)


def batch_point_clouds(
    clouds: Sequence[tuple[np.ndarray | torch.Tensor, np.ndarray | torch.Tensor]],
    device: torch.device | str | None = None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Pad clouds [(points (N_i, 3), colors (N_i, 3))] to the longest.

    Returns float32 tensors points (B, N, 3) and colors (B, N, 3), zero in the padding, and
    ``valid`` (B, N) bool, True on real points; N = max N_i (0 if every cloud is empty).
    """
    if not clouds:
        raise ValueError("batch_point_clouds needs at least one cloud")
    tensors = []
    for index, (points, colors) in enumerate(clouds):
        points = torch.as_tensor(points, dtype=torch.float32)
        colors = torch.as_tensor(colors, dtype=torch.float32)
        if points.ndim != 2 or points.shape[1] != 3 or colors.shape != points.shape:
            raise ValueError(
                f"cloud {index}: points and colors must both be (N, 3), got "
                f"{tuple(points.shape)} and {tuple(colors.shape)}"
            )
        tensors.append((points, colors))
    longest = max(len(points) for points, _ in tensors)
    batch_points = torch.zeros(len(tensors), longest, 3)
    batch_colors = torch.zeros(len(tensors), longest, 3)
    valid = torch.zeros(len(tensors), longest, dtype=torch.bool)
    for index, (points, colors) in enumerate(tensors):
        batch_points[index, : len(points)] = points
        batch_colors[index, : len(colors)] = colors
        valid[index, : len(points)] = True
    return batch_points.to(device), batch_colors.to(device), valid.to(device)
