"""Analytic depth images of a horizontal plane (a table top), for tests and benchmarks.

Exact by construction: each pixel's ray from the camera centre is intersected with the plane
z = height of the cell frame, so the lifted cloud must land on that plane.
"""

from __future__ import annotations

import numpy as np

from pa_bicoop_ros.geometry.camera import PinholeIntrinsics, backproject


def plane_depth_image(
    intrinsics: PinholeIntrinsics, T_cell_camera: np.ndarray, height_m: float
) -> np.ndarray:
    """Depth (H, W) float32 in metres of the plane z = height_m; 0 where a ray never meets it."""
    rows, columns = np.mgrid[0 : intrinsics.height, 0 : intrinsics.width]
    uv = np.stack([columns, rows], -1).astype(np.float64)
    # A ray at unit optical depth, rotated into the cell frame: its z rate per metre of depth.
    rays_camera = backproject(intrinsics, uv, np.ones(uv.shape[:-1]))
    T_cell_camera = np.asarray(T_cell_camera, dtype=np.float64)
    z_per_depth = rays_camera @ T_cell_camera[2, :3]
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = (height_m - T_cell_camera[2, 3]) / z_per_depth
    return np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float32)
