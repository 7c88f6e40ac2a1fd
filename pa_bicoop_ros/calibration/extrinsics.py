"""The camera's pose in the cell from a ChArUco board lying at a known pose on the table.

Each frame's ChArUco corners are detected (OpenCV's aruco module) and matched to the board's
corners; the camera does not move, so one pose is solved from every frame's corners at once (a
planar PnP, IPPE then Levenberg-Marquardt) and each frame is solved alone for the spread. The
images are taken as rectified (the project's convention): the intrinsics are K of camera_info.
The camera's optical-frame pose in the cell is then T_cell_board T_board_opencv T_opencv_camera.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pa_bicoop_ros.calibration.board import BoardSpec
from pa_bicoop_ros.errors import InputError
from pa_bicoop_ros.geometry.camera import PinholeIntrinsics
from pa_bicoop_ros.geometry.rotations import euler_to_matrix
from pa_bicoop_ros.geometry.se3 import compose, invert, make_transform

# The board lies flat between the arms: its centre 18 cm in front of the line through the two
# bases (towards the camera), midway between them, its long side along that line and its printed
# top edge towards the arms. x y z (m), roll pitch yaw (deg, the project's extrinsic x-y-z).
DEFAULT_BOARD_POSE = (0.18, 0.0, 0.0, 0.0, 0.0, 90.0)
MIN_CORNERS = 6  # a frame with fewer ChArUco corners does not constrain the pose well
# A frame whose corners fit the board worse than this is not this board (or not flat).
MAX_REPROJECTION_PX = 2.0


class CalibrationError(InputError):
    """The frames cannot give the camera's pose (no board in view, a board of another spec)."""


def board_pose(values: tuple[float, ...] | list[float]) -> np.ndarray:
    """T_cell_board from x y z (m) roll pitch yaw (deg)."""
    x, y, z, roll, pitch, yaw = (float(v) for v in values)
    return make_transform(euler_to_matrix(np.array([roll, pitch, yaw])), np.array([x, y, z]))


@dataclass(frozen=True, eq=False)
class BoardDetection:
    """One frame's view of the board: the matched ChArUco corners and every marker of the dictionary seen."""

    corner_ids: np.ndarray  # (n,) int
    image_points: np.ndarray  # (n, 2) float, pixels (u, v)
    marker_ids: np.ndarray  # (m,) int


class BoardDetector:
    """Finds one board's ChArUco corners in colour images; reuse it for every frame."""

    def __init__(self, board: BoardSpec) -> None:
        self.board = board
        self._board = board.opencv_board()
        self._detector = cv2.aruco.CharucoDetector(self._board)
        self._board_ids = set(int(i) for i in self._board.getIds().ravel())

    def detect(self, rgb: np.ndarray) -> BoardDetection:
        gray = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY) if rgb.ndim == 3 else rgb
        corners, corner_ids, _, marker_ids = self._detector.detectBoard(gray)
        if corner_ids is None:
            corner_ids, corners = np.zeros(0, int), np.zeros((0, 2))
        markers = np.zeros(0, int) if marker_ids is None else marker_ids.ravel().astype(int)
        return BoardDetection(corner_ids.ravel().astype(int), corners.reshape(-1, 2).astype(np.float64), markers)

    def foreign_markers(self, detection: BoardDetection) -> list[int]:
        """Markers of the dictionary that this board does not carry: a board of another layout."""
        return sorted(set(detection.marker_ids.tolist()) - self._board_ids)

    def object_points(self, corner_ids: np.ndarray) -> np.ndarray:
        """The corners (n, 3) in OpenCV's board frame."""
        return np.asarray(self._board.getChessboardCorners(), dtype=np.float64)[corner_ids]


@dataclass(frozen=True, eq=False)
class CameraCalibration:
    T_cell_camera: np.ndarray  # 4x4, the optical frame in the cell
    reprojection_rms_px: float  # of the joint solution over every corner of every frame
    reprojection_max_px: float
    spread_mm: float  # RMS distance of the per-frame camera positions from the joint one
    spread_deg: float  # RMS angle of the per-frame camera rotations from the joint one
    frames_used: int
    frames_skipped: int  # fewer than MIN_CORNERS corners
    corners_per_frame: float

    def as_dict(self) -> dict:
        return {
            "reprojection_rms_px": self.reprojection_rms_px,
            "reprojection_max_px": self.reprojection_max_px,
            "spread_mm": self.spread_mm,
            "spread_deg": self.spread_deg,
            "frames_used": self.frames_used,
            "frames_skipped": self.frames_skipped,
            "corners_per_frame": self.corners_per_frame,
        }


def rotation_angle_deg(rotation: np.ndarray) -> float:
    """The angle of a rotation matrix, in degrees."""
    cosine = np.clip((np.trace(rotation) - 1.0) / 2.0, -1.0, 1.0)
    return float(np.degrees(np.arccos(cosine)))


def calibrate_camera(
    detections: list[BoardDetection],
    detector: BoardDetector,
    intrinsics: PinholeIntrinsics,
    T_cell_board: np.ndarray,
) -> CameraCalibration:
    """The camera's pose from the board's detections in frames of one still camera."""
    if not detections:
        raise CalibrationError("no frames to calibrate from")
    _refuse_foreign_board(detections, detector)
    usable = [d for d in detections if len(d.corner_ids) >= MIN_CORNERS]
    if not usable:
        raise CalibrationError(_why_no_corners(detections, detector.board))
    camera_matrix = np.array([[intrinsics.fx, 0, intrinsics.cx], [0, intrinsics.fy, intrinsics.cy], [0, 0, 1.0]])
    objects = [detector.object_points(d.corner_ids) for d in usable]
    images = [d.image_points for d in usable]
    T_camera_opencv, errors = _solve_planar_pnp(np.concatenate(objects), np.concatenate(images), camera_matrix)
    rms = float(np.sqrt(np.mean(errors**2)))
    if rms > MAX_REPROJECTION_PX:
        raise CalibrationError(
            f"the detected corners fit the board {detector.board.describe()} only to {rms:.1f} px RMS "
            f"(at most {MAX_REPROJECTION_PX} px expected): is --board the spec of the board in view, lying flat, "
            "and is camera_info the calibration of this stream?"
        )
    T_cell_opencv = compose(T_cell_board, detector.board.T_board_opencv())
    T_cell_camera = compose(T_cell_opencv, invert(T_camera_opencv))
    deviations_mm, deviations_deg = [], []
    for object_points, image_points in zip(objects, images):
        T_frame = compose(T_cell_opencv, invert(_solve_planar_pnp(object_points, image_points, camera_matrix)[0]))
        deviations_mm.append(1000.0 * np.linalg.norm(T_frame[:3, 3] - T_cell_camera[:3, 3]))
        deviations_deg.append(rotation_angle_deg(T_cell_camera[:3, :3].T @ T_frame[:3, :3]))
    return CameraCalibration(
        T_cell_camera=T_cell_camera,
        reprojection_rms_px=rms,
        reprojection_max_px=float(errors.max()),
        spread_mm=float(np.sqrt(np.mean(np.square(deviations_mm)))),
        spread_deg=float(np.sqrt(np.mean(np.square(deviations_deg)))),
        frames_used=len(usable),
        frames_skipped=len(detections) - len(usable),
        corners_per_frame=float(np.mean([len(d.corner_ids) for d in usable])),
    )


def _solve_planar_pnp(object_points: np.ndarray, image_points: np.ndarray,
                      camera_matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """T_camera_opencv-board and each corner's reprojection error (px)."""
    ok, rvec, tvec = cv2.solvePnP(object_points, image_points, camera_matrix, None, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        raise CalibrationError("OpenCV's PnP found no pose for the board's corners")
    rvec, tvec = cv2.solvePnPRefineLM(object_points, image_points, camera_matrix, None, rvec, tvec)
    projected, _ = cv2.projectPoints(object_points, rvec, tvec, camera_matrix, None)
    errors = np.linalg.norm(projected.reshape(-1, 2) - image_points, axis=1)
    return make_transform(cv2.Rodrigues(rvec)[0], tvec.ravel()), errors


def _refuse_foreign_board(detections: list[BoardDetection], detector: BoardDetector) -> None:
    foreign = sorted({marker for d in detections for marker in detector.foreign_markers(d)})
    if foreign:
        raise CalibrationError(
            f"markers {foreign} of {detector.board.dictionary} are in view but not on the board "
            f"{detector.board.describe()}: is --board the spec of the printed board?"
        )


def _why_no_corners(detections: list[BoardDetection], board: BoardSpec) -> str:
    most_markers = max(len(d.marker_ids) for d in detections)
    most_corners = max(len(d.corner_ids) for d in detections)
    if most_markers == 0:
        return (
            f"no {board.dictionary} marker in any of {len(detections)} frames: is the board in view, lit and "
            f"unobstructed, and is it {board.describe()}?"
        )
    return (
        f"at most {most_markers} markers and {most_corners} ChArUco corners in a frame of {len(detections)}, "
        f"{MIN_CORNERS} corners needed: show more of the board {board.describe()}, or check --board "
        "(a board printed by another generator may need OpenCV's legacy pattern)"
    )
