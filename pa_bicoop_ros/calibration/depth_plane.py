"""An independent check of a camera calibration from depth: the table plane the depth image sees.

The colour calibration puts the board, and so the table, at z = 0 of the cell. The depth pixels on
the board, lifted with the colour intrinsics and moved into the cell by the calibrated pose, must
lie on that plane too; when they do not, the depth disagrees with the colour image: a wrong depth
scale (a plane too far or too near), depth not registered to colour (shifted, tilted), or a board
that is not flat on the table (then the colour pose itself is tilted).
"""

from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass

import cv2
import numpy as np

from pa_bicoop_ros.calibration.board import BoardSpec
from pa_bicoop_ros.geometry.camera import PinholeIntrinsics, depth_to_points, project
from pa_bicoop_ros.geometry.se3 import apply, compose, invert

OFFSET_TOLERANCE_MM = 5.0
TILT_TOLERANCE_DEG = 0.5
MIN_PIXELS = 200
_BOARD_INSET = 0.9  # of the board's extent: the plane is fitted well inside its edges
_OUTLIER_MADS = 4.0


@dataclass(frozen=True)
class TablePlaneCheck:
    """The depth plane against the cell's z = 0: offset (mm, at the board's centre) and tilt (deg)."""

    offset_mm: float | None
    tilt_deg: float | None
    pixels: int
    problem: str | None  # None: the plane agrees; else why it does not, or why it was not checked

    @property
    def agrees(self) -> bool:
        return self.problem is None

    def as_dict(self) -> dict:
        return asdict(self) | {"agrees": self.agrees}


def median_depth(depth_images: list[np.ndarray]) -> np.ndarray:
    """Per pixel, the median of the frames' returns (0 where no frame had one): sensor noise averages out."""
    stack = np.stack(depth_images).astype(np.float32)
    stack[~(stack > 0)] = np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # pixels no frame saw: NaN, then 0
        median = np.nanmedian(stack, axis=0)
    return np.nan_to_num(median, nan=0.0)


def check_table_plane(
    depth_m: np.ndarray,
    intrinsics: PinholeIntrinsics,
    T_cell_camera: np.ndarray,
    board: BoardSpec,
    T_cell_board: np.ndarray,
) -> TablePlaneCheck:
    """Fit a plane to the depth pixels on the board and compare it with the cell's z = 0."""
    mask = _board_mask(intrinsics, T_cell_camera, board, T_cell_board)
    cloud = depth_to_points(np.where(mask, depth_m, 0.0), intrinsics, T_cell_camera)
    points = cloud.points
    if len(points) < MIN_PIXELS:
        return TablePlaneCheck(None, None, len(points),
                               f"only {len(points)} depth pixels on the board (need {MIN_PIXELS}): not checked")
    # z = a x + b y + c, least squares, then once more without the outliers (a cable, a hand).
    design = np.column_stack([points[:, 0], points[:, 1], np.ones(len(points))])
    keep = np.ones(len(points), dtype=bool)
    for _ in range(2):
        coefficients, *_ = np.linalg.lstsq(design[keep], points[keep, 2], rcond=None)
        residuals = points[:, 2] - design @ coefficients
        spread = np.median(np.abs(residuals[keep] - np.median(residuals[keep]))) + 1e-6
        keep = np.abs(residuals) <= _OUTLIER_MADS * 1.4826 * spread + 1e-4
    a, b, c = coefficients
    centre = T_cell_board[:3, 3]
    offset_mm = 1000.0 * float(a * centre[0] + b * centre[1] + c - centre[2])
    tilt_deg = float(np.degrees(np.arccos(1.0 / np.sqrt(a * a + b * b + 1.0))))
    problems = []
    if abs(offset_mm) > OFFSET_TOLERANCE_MM:
        problems.append(f"{offset_mm:+.1f} mm off the table (at most {OFFSET_TOLERANCE_MM:g})")
    if tilt_deg > TILT_TOLERANCE_DEG:
        problems.append(f"tilted {tilt_deg:.2f} deg (at most {TILT_TOLERANCE_DEG:g})")
    problem = None
    if problems:
        problem = (
            "the depth image's table plane is " + " and ".join(problems)
            + ": a wrong depth scale, depth not registered to colour, or a board not flat on the table"
        )
    return TablePlaneCheck(offset_mm, tilt_deg, int(keep.sum()), problem)


def _board_mask(intrinsics: PinholeIntrinsics, T_cell_camera: np.ndarray, board: BoardSpec,
                T_cell_board: np.ndarray) -> np.ndarray:
    width, height = board.size_m
    half = _BOARD_INSET * np.array([width, height]) / 2
    corners = np.array([[-half[0], -half[1], 0], [half[0], -half[1], 0], [half[0], half[1], 0], [-half[0], half[1], 0]])
    in_camera = apply(compose(invert(T_cell_camera), T_cell_board), corners)
    mask = np.zeros((intrinsics.height, intrinsics.width), dtype=np.uint8)
    if np.all(in_camera[:, 2] > 0):
        polygon = np.round(project(intrinsics, in_camera).uv).astype(np.int32)
        cv2.fillPoly(mask, [polygon], 1)
    return mask.astype(bool)
