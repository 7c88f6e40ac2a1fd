"""The cell file (config/cell.yaml) loaded into the cell's working objects.

A cell is what calibration of a real rig produces and what the simulator is built from: both arms'
base poses in the cell frame C_bc, the joint limits, each arm's servo calibration, the RGB-D
cameras, the workspace the policy sees, and the safety limits every command of the cell is held
to. The file is validated by its schema (cell/cell_file.py): every problem is a `ConfigError`
naming file and key.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydantic import ConfigDict, SkipValidation

from pa_bicoop_ros.cell.cell_file import (
    ARM_JOINTS,
    ARM_SIDES,
    ArmSection,
    Box,
    CameraSection,
    CameraTopics,
    CellFile,
    JointLimit,
    SafetyLimits,
)
from pa_bicoop_ros.cell.servo_calibration import ServoCalibration
from pa_bicoop_ros.configuration import ConfigError, load_config
from pa_bicoop_ros.geometry.camera import PinholeIntrinsics
from pa_bicoop_ros.resources import default_cell_file, share_directory

GRIPPER_INDEX = ARM_JOINTS.index("grip_joint")


@dataclass(frozen=True, eq=False)
class ArmConfig:
    side: str
    prefix: str
    base_pose: np.ndarray  # 4x4, the arm's base_link in the cell frame
    servo_calibration: dict[str, ServoCalibration]
    # Measured geometry (`pa-bicoop calibrate arm`); None: the URDF's. The shoulder axis's height
    # above base_link, the gripping point's distance past the wrist-pitch axis.
    shoulder_height_m: float | None = None
    tool_offset_m: float | None = None

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The arm's names on /joint_states, e.g. left_arm_joint1 .. left_grip_joint."""
        return tuple(self.prefix + joint for joint in ARM_JOINTS)

    def frame(self, link: str) -> str:
        """Name of one of the arm's URDF links in the two-arm cell model, e.g. left_tool."""
        return self.prefix + link


@dataclass(frozen=True, eq=False)
class CameraConfig:
    name: str
    topics: CameraTopics
    intrinsics: PinholeIntrinsics
    depth_range: tuple[float, float]
    pose_in_cell: np.ndarray  # 4x4, the optical frame (z forward, x right, y down) in the cell frame


@dataclass(frozen=True, eq=False)
class WorkspaceBounds:
    minimum: np.ndarray
    maximum: np.ndarray

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Which of the (..., 3) points lie inside the bounds (boundary included)."""
        points = np.asarray(points)
        return np.all((points >= self.minimum) & (points <= self.maximum), axis=-1)

    @property
    def size(self) -> np.ndarray:
        return self.maximum - self.minimum

    def encloses(self, other: "WorkspaceBounds") -> bool:
        """Whether `other` lies inside these bounds (touching them included)."""
        return bool(np.all(other.minimum >= self.minimum) and np.all(other.maximum <= self.maximum))


class SafetyConfig(SafetyLimits):
    """The cell file's `safety:` section, its box as WorkspaceBounds."""

    model_config = ConfigDict(arbitrary_types_allowed=True)

    workspace: SkipValidation[WorkspaceBounds]  # the tools stay inside; it lies inside the policy's scene box


@dataclass(frozen=True, eq=False)
class CellConfig:
    name: str
    source: Path
    urdf_path: Path
    arms: dict[str, ArmConfig]
    joint_limits: tuple[JointLimit, ...]  # one per ARM_JOINTS entry, shared by both arms
    home: np.ndarray  # (6,) joint configuration of one arm
    cameras: dict[str, CameraConfig]
    workspace: WorkspaceBounds  # the policy's scene box: its point cloud crop and virtual views
    safety: SafetyConfig
    lower_limits: np.ndarray = field(init=False)
    upper_limits: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "lower_limits", np.array([limit.lower for limit in self.joint_limits]))
        object.__setattr__(self, "upper_limits", np.array([limit.upper for limit in self.joint_limits]))

    @property
    def joint_names(self) -> tuple[str, ...]:
        """All twelve joint names, left arm first: the order of the cell's joint vectors."""
        return self.arms["left"].joint_names + self.arms["right"].joint_names


def load_cell(file: str | Path | None = None) -> CellConfig:
    """Load and validate a cell file (the shipped config/cell.yaml when none is given)."""
    path = Path(file) if file is not None else default_cell_file()
    cell = load_config(CellFile, path)
    safety = cell.safety.model_dump(exclude={"workspace"})
    return CellConfig(
        name=cell.name,
        source=path,
        urdf_path=_resolve_urdf(cell.urdf, path),
        arms={side: _arm(getattr(cell.arms, side), side) for side in ARM_SIDES},
        joint_limits=tuple(getattr(cell.joint_limits, joint) for joint in ARM_JOINTS),
        home=np.array(cell.home),
        cameras={name: _camera(camera, name) for name, camera in cell.cameras.items()},
        workspace=_bounds(cell.workspace),
        safety=SafetyConfig(workspace=_bounds(cell.safety.workspace), **safety),
    )


def _resolve_urdf(urdf: str, cell_file: Path) -> Path:
    """An absolute path, or one relative to the cell file's folder, else to the package share root."""
    relative = Path(urdf)
    candidates = [relative] if relative.is_absolute() else [
        cell_file.parent / relative,
        share_directory() / relative,
    ]
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise ConfigError(str(cell_file), "urdf", f"no such file: {', '.join(str(c) for c in candidates)}")


def _arm(arm: ArmSection, side: str) -> ArmConfig:
    return ArmConfig(
        side=side,
        prefix=arm.prefix,
        base_pose=arm.base_pose.matrix(),
        servo_calibration={joint: getattr(arm.servo_calibration, joint) for joint in ARM_JOINTS},
        shoulder_height_m=arm.geometry.shoulder_height_m,
        tool_offset_m=arm.geometry.tool_offset_m,
    )


def _camera(camera: CameraSection, name: str) -> CameraConfig:
    k = camera.intrinsics
    return CameraConfig(
        name=name,
        topics=camera.topics,
        intrinsics=PinholeIntrinsics(fx=k.fx, fy=k.fy, cx=k.cx, cy=k.cy, width=camera.width, height=camera.height),
        depth_range=camera.depth_range,
        pose_in_cell=camera.pose_in_cell.matrix(),
    )


def _bounds(box: Box) -> WorkspaceBounds:
    return WorkspaceBounds(minimum=np.array(box.min), maximum=np.array(box.max))
