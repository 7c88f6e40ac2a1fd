"""The cell file drawn over a camera image: both arms' links at measured joints, and the workspace box.

The links are the safety layer's capsules (control.safety.CellCapsules: the URDF's collision
shapes, placed by the cell's Pinocchio model) drawn as their axes; where they fall on the arms in
the image, the base poses, the servo calibration and the camera pose agree. The workspace box is
what the policy's point cloud is cropped to.
"""

from __future__ import annotations

import cv2
import numpy as np

from pa_bicoop_ros.cell.config import ARM_SIDES, CameraConfig, CellConfig
from pa_bicoop_ros.control.safety import CellCapsules
from pa_bicoop_ros.geometry.camera import project
from pa_bicoop_ros.geometry.se3 import apply, invert
from pa_bicoop_ros.kinematics.cell_model import CellKinematics

ARM_COLOURS = {"left": (40, 220, 255), "right": (255, 60, 200)}  # rgb
WORKSPACE_COLOUR = (80, 255, 80)
_NEAR_M = 0.01  # segments are clipped to this far in front of the camera


class CellOverlay:
    """Draws one camera's view of the cell file; reuse it for every frame of that camera."""

    def __init__(self, cell: CellConfig, camera: CameraConfig, kinematics: CellKinematics | None = None) -> None:
        self.cell = cell
        self.camera = camera
        self.capsules = CellCapsules(kinematics or CellKinematics(cell), cell.safety.gripper_radius_m)
        self._T_camera_cell = invert(camera.pose_in_cell)
        width = camera.intrinsics.width
        self.link_thickness = max(2, round(width / 200))
        self.box_thickness = max(1, round(width / 400))

    def links_mask(self, q_cell: np.ndarray) -> np.ndarray:
        """(H, W) bool: the pixels the links of both arms are drawn on."""
        return np.any([self._arm_layer(q_cell, side) for side in ARM_SIDES], axis=0)

    def workspace_mask(self) -> np.ndarray:
        low, high = self.cell.workspace.minimum, self.cell.workspace.maximum
        # Corner i is at the high end of each axis whose bit is set in i; edges join corners one bit apart.
        corners = np.array([[(high if (i >> axis) & 1 else low)[axis] for axis in range(3)] for i in range(8)])
        edges = [(i, i | 1 << axis) for i in range(8) for axis in range(3) if not (i >> axis) & 1]
        return self._segments_mask(corners[np.array(edges)], self.box_thickness)

    def draw(self, rgb: np.ndarray, q_cell: np.ndarray) -> np.ndarray:
        """The image with the workspace box, then each arm's links, painted over it."""
        k = self.camera.intrinsics
        if rgb.shape[:2] != (k.height, k.width):
            raise ValueError(f"the image is {rgb.shape[1]}x{rgb.shape[0]}, camera {self.camera.name} "
                             f"{k.width}x{k.height}")
        image = rgb.copy()
        image[self.workspace_mask()] = WORKSPACE_COLOUR
        for side in ARM_SIDES:
            image[self._arm_layer(q_cell, side)] = ARM_COLOURS[side]
        return image

    def _arm_layer(self, q_cell: np.ndarray, side: str) -> np.ndarray:
        ends = self.capsules.place(np.asarray(q_cell, dtype=np.float64)).ends
        indices = self.capsules.left if side == "left" else self.capsules.right
        return self._segments_mask(ends[indices], self.link_thickness)

    def _segments_mask(self, segments_cell: np.ndarray, thickness: int) -> np.ndarray:
        """Segments (n, 2, 3) in the cell frame, clipped to the front of the camera, rasterised."""
        k = self.camera.intrinsics
        mask = np.zeros((k.height, k.width), dtype=np.uint8)
        ends = apply(self._T_camera_cell, segments_cell.reshape(-1, 3)).reshape(-1, 2, 3)
        for start, end in ends:
            if start[2] < _NEAR_M and end[2] < _NEAR_M:
                continue
            if start[2] < _NEAR_M or end[2] < _NEAR_M:
                t = (_NEAR_M - start[2]) / (end[2] - start[2])
                clipped = start + t * (end - start)
                start, end = (clipped, end) if start[2] < _NEAR_M else (start, clipped)
            uv = project(k, np.stack([start, end])).uv
            if not np.all(np.isfinite(uv)) or np.abs(uv).max() > 1e6:
                continue
            (u0, v0), (u1, v1) = np.round(uv).astype(int)
            cv2.line(mask, (int(u0), int(v0)), (int(u1), int(v1)), 1, thickness, cv2.LINE_8)
        return mask.astype(bool)
