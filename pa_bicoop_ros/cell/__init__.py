"""The cell description: two DoFbot arms, their calibration and limits, the cameras, the workspace."""

from pa_bicoop_ros.cell.cell_file import ARM_JOINTS, ARM_SIDES, JointLimit
from pa_bicoop_ros.cell.config import ArmConfig, CameraConfig, CellConfig, SafetyConfig, WorkspaceBounds, load_cell
from pa_bicoop_ros.cell.servo_calibration import SERVO_RANGE_DEG, ServoCalibration

__all__ = [
    "ARM_JOINTS",
    "ARM_SIDES",
    "ArmConfig",
    "CameraConfig",
    "CellConfig",
    "JointLimit",
    "SERVO_RANGE_DEG",
    "SafetyConfig",
    "ServoCalibration",
    "WorkspaceBounds",
    "load_cell",
]
