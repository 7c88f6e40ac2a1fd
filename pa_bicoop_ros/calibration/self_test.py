"""The calibration's self-test in the simulator: a board on the table, a camera moved off the cell file's pose.

The simulated camera is put where the cell file says, moved by `perturb_cm` in a random direction and
turned by `perturb_deg` about a random axis through its optical centre; the board's texture lies on
the table at the board pose. The frames it renders (each with its own sensor noise) go through the
same calibration as a bag's, and the recovered pose is compared with the true, perturbed one.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

import pa_bicoop_ros.sim  # noqa: F401  (the MUJOCO_GL default, before mujoco is imported)
from pa_bicoop_ros.calibration.board import BoardSpec
from pa_bicoop_ros.calibration.depth_plane import TablePlaneCheck, check_table_plane, median_depth
from pa_bicoop_ros.calibration.extrinsics import BoardDetector, CameraCalibration, calibrate_camera, rotation_angle_deg
from pa_bicoop_ros.calibration.simulated_board import add_calibration_board
from pa_bicoop_ros.cell.config import CameraConfig, CellConfig
from pa_bicoop_ros.geometry.rotations import quaternion_to_matrix
from pa_bicoop_ros.geometry.se3 import compose, make_transform
from pa_bicoop_ros.perception.point_cloud import CameraFrame
from pa_bicoop_ros.sim.mjcf import build_cell_spec
from pa_bicoop_ros.sim.rendering import CameraRenderer, resized_camera, with_cameras
from pa_bicoop_ros.sim.simulation import CellSimulation

SENSOR_NOISE_GREY_LEVELS = 2.0  # standard deviation of the colour noise added to each rendered frame


@dataclass(frozen=True, eq=False)
class SelfTestResult:
    calibration: CameraCalibration
    table_plane: TablePlaneCheck
    T_cell_camera_true: np.ndarray
    translation_error_mm: float
    rotation_error_deg: float


def perturbed_pose(T_cell_camera: np.ndarray, distance_m: float, angle_deg: float,
                   rng: np.random.Generator) -> np.ndarray:
    """The pose moved by `distance_m` along a random direction and turned `angle_deg` about a random axis."""
    direction, axis = (v / np.linalg.norm(v) for v in rng.normal(size=(2, 3)))
    half = np.radians(angle_deg) / 2
    turn = quaternion_to_matrix(np.concatenate([np.sin(half) * axis, [np.cos(half)]]))
    moved = compose(T_cell_camera, make_transform(turn, np.zeros(3)))
    moved[:3, 3] += distance_m * direction
    return moved


def render_board_frames(
    cell: CellConfig, camera: CameraConfig, board: BoardSpec, T_cell_board: np.ndarray, frames: int,
    rng: np.random.Generator
) -> tuple[list[CameraFrame], np.ndarray]:
    """`frames` noisy RGB-D frames of the camera (its pose: the true one) and the board pose as drawn."""
    scene_cell = with_cameras(cell, [camera])
    spec = build_cell_spec(scene_cell)
    T_drawn = add_calibration_board(spec, board, T_cell_board)
    sim = CellSimulation(scene_cell, spec.compile())
    with CameraRenderer(sim.model, camera) as renderer:
        rendered = renderer.render(sim.data)
    result = []
    for _ in range(frames):
        noise = rng.normal(0.0, SENSOR_NOISE_GREY_LEVELS, rendered.rgb.shape)
        rgb = np.clip(rendered.rgb + noise, 0, 255).astype(np.uint8)
        result.append(CameraFrame(rgb, rendered.depth_m, camera.intrinsics, camera.pose_in_cell, camera.depth_range))
    return result, T_drawn


def run_self_test(
    cell: CellConfig,
    camera_name: str,
    board: BoardSpec,
    T_cell_board: np.ndarray,
    perturb_cm: float,
    perturb_deg: float,
    width: int,
    height: int,
    frames: int = 3,
    seed: int = 0,
) -> SelfTestResult:
    rng = np.random.default_rng(seed)
    nominal = resized_camera(cell.cameras[camera_name], width, height)
    true_pose = perturbed_pose(nominal.pose_in_cell, perturb_cm / 100.0, perturb_deg, rng)
    camera = dataclasses.replace(nominal, pose_in_cell=true_pose)
    rendered, T_drawn = render_board_frames(cell, camera, board, T_cell_board, frames, rng)
    detector = BoardDetector(board)
    calibration = calibrate_camera([detector.detect(f.rgb) for f in rendered], detector, camera.intrinsics, T_drawn)
    estimate = calibration.T_cell_camera
    plane = check_table_plane(median_depth([f.depth_m for f in rendered]), camera.intrinsics, estimate, board, T_drawn)
    return SelfTestResult(
        calibration=calibration,
        table_plane=plane,
        T_cell_camera_true=true_pose,
        translation_error_mm=1000.0 * float(np.linalg.norm(estimate[:3, 3] - true_pose[:3, 3])),
        rotation_error_deg=rotation_angle_deg(true_pose[:3, :3].T @ estimate[:3, :3]),
    )
