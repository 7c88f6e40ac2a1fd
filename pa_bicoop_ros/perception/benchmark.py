"""`pa-bicoop bench render`: RGB-D -> cloud and cloud -> virtual views, timed on the CPU.

Scene: the default cell's 1280x720 front camera looking at the table plane (z = 0), which fills
every pixel, so the lift does its full work. The renderer draws 20k points spread uniformly over
the workspace into the 3 default views (batch 1). ``--config`` is not used by this target.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np
import torch

from pa_bicoop_ros.cell import load_cell
from pa_bicoop_ros.perception.point_cloud import (
    CameraFrame,
    batch_point_clouds,
    fuse_point_cloud,
    lifting_stride,
)
from pa_bicoop_ros.perception.synthetic_depth import plane_depth_image
from pa_bicoop_ros.perception.virtual_views import VirtualViews

THREADS = 2
RENDER_POINTS = 20_000
IMAGE_SIZES = (64, 128, 220)
STRIDES = (1, 2, 4, 8)


def _median_ms(function: Callable[[], object], repeats: int, warmup: int = 3) -> float:
    for _ in range(warmup):
        function()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times) * 1e3


def render_benchmark(args: argparse.Namespace) -> dict[str, float | int | str]:
    """Median milliseconds of the cloud fusion per stride and of render / heatmap decoding per size.

    ``cloud_ms_median`` lifts every pixel; ``cloud_stride_for_S`` is the stride lifting_stride picks
    for S-pixel views, whose ``cloud_ms_median_strideN`` is the figure a pipeline at that size pays.
    """
    torch.set_num_threads(THREADS)
    cell = load_cell()
    camera = next(iter(cell.cameras.values()))
    depth = plane_depth_image(camera.intrinsics, camera.pose_in_cell, 0.0)
    rgb = np.random.default_rng(0).integers(0, 256, depth.shape + (3,), dtype=np.uint8)
    frame = CameraFrame.from_camera(camera, rgb, depth)

    figures: dict[str, float | int | str] = {"device": "cpu", "threads": THREADS}
    for stride in STRIDES:
        key = "cloud_ms_median" if stride == 1 else f"cloud_ms_median_stride{stride}"
        figures[key] = _median_ms(
            lambda: fuse_point_cloud([frame], cell.workspace, RENDER_POINTS, stride), repeats=15
        )
    figures["cloud_points"] = RENDER_POINTS

    generator = torch.Generator().manual_seed(0)
    low = torch.as_tensor(cell.workspace.minimum, dtype=torch.float32)
    high = torch.as_tensor(cell.workspace.maximum, dtype=torch.float32)
    points = low + torch.rand(RENDER_POINTS, 3, generator=generator) * (high - low)
    cloud = batch_point_clouds([(points, torch.rand(RENDER_POINTS, 3, generator=generator))])
    figures["render_points"] = RENDER_POINTS
    for size in IMAGE_SIZES:
        renderer = VirtualViews.from_workspace(cell.workspace, image_size=size)
        # The stride that still samples every voxel at this size: which cloud figure applies.
        figures[f"cloud_stride_for_{size}"] = lifting_stride(
            camera.intrinsics, camera.pose_in_cell, cell.workspace, float(renderer.voxel_size.min())
        )
        figures[f"render_ms_median_{size}"] = _median_ms(lambda: renderer.render(*cloud), repeats=30)
        logits = torch.randn(1, renderer.view_count, size, size, generator=generator)
        figures[f"heatmaps_to_points_ms_median_{size}"] = _median_ms(
            lambda: renderer.heatmaps_to_points(logits), repeats=10
        )
    return figures
