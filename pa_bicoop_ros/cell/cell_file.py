"""The cell file's schema (config/cell.yaml): every key, its type and range, and the checks across keys.

`load_cell` (cell/config.py) validates a file with `CellFile`, then builds the cell's working objects
(4x4 poses, arrays, the resolved URDF) from it. `SafetyLimits` is also the schema of the limits one
safety layer applies (control/safety.py).
"""

from __future__ import annotations

from typing import Annotated, Generic, TypeVar

import numpy as np
from pydantic import Field, field_validator, model_validator

from pa_bicoop_ros.cell.servo_calibration import SERVO_RANGE_DEG, ServoCalibration
from pa_bicoop_ros.configuration import ConfigSchema, Integer, Name, NonNegative, Number, Positive, key_error, vector
from pa_bicoop_ros.geometry.se3 import transform_from_pose

_QUATERNION_NORM_TOLERANCE = 1e-3
Entry = TypeVar("Entry")


class PerJoint(ConfigSchema, Generic[Entry]):
    """One entry per joint of an arm, in the order every per-arm vector of the project uses."""

    arm_joint1: Entry
    arm_joint2: Entry
    arm_joint3: Entry
    arm_joint4: Entry
    arm_joint5: Entry
    grip_joint: Entry


ARM_JOINTS = tuple(PerJoint.model_fields)


class JointLimit(ConfigSchema):
    lower: Number
    upper: Number
    velocity: Positive
    acceleration: Positive
    jerk: Positive

    @model_validator(mode="after")
    def _ordered(self) -> JointLimit:
        if self.lower >= self.upper:
            raise key_error(f"must be above lower ({self.lower:g}), got {self.upper:g}", "upper")
        return self


class Pose(ConfigSchema):
    xyz: vector(3)
    quat_xyzw: vector(4)

    @field_validator("quat_xyzw")
    @classmethod
    def _unit(cls, quaternion: tuple[float, ...]) -> tuple[float, ...]:
        norm = float(np.linalg.norm(quaternion))
        if abs(norm - 1.0) > _QUATERNION_NORM_TOLERANCE:
            raise key_error(f"must be a unit quaternion (x y z w), its norm is {norm:.6g}")
        return quaternion

    def matrix(self) -> np.ndarray:
        """4x4, the quaternion normalised."""
        quaternion = np.asarray(self.quat_xyzw)
        return transform_from_pose(np.asarray(self.xyz), quaternion / np.linalg.norm(quaternion))


class ArmGeometry(ConfigSchema):
    """Measured geometry (`pa-bicoop calibrate arm`); a missing key: the URDF's."""

    shoulder_height_m: Positive | None = None  # the shoulder axis's height above base_link
    tool_offset_m: Positive | None = None  # the gripping point's distance past the wrist-pitch axis


class ArmSection(ConfigSchema):
    prefix: Name
    base_pose: Pose
    servo_calibration: PerJoint[ServoCalibration]
    geometry: ArmGeometry = ArmGeometry()


class ArmsSection(ConfigSchema):
    left: ArmSection
    right: ArmSection

    @model_validator(mode="after")
    def _distinct_prefixes(self) -> ArmsSection:
        if self.left.prefix == self.right.prefix:
            raise key_error("both arms have the same joint-name prefix", "right.prefix")
        return self


ARM_SIDES = tuple(ArmsSection.model_fields)


class CameraTopics(ConfigSchema):
    color: Name
    depth: Name
    camera_info: Name


class Intrinsics(ConfigSchema):
    fx: Positive
    fy: Positive
    cx: Number
    cy: Number


class CameraSection(ConfigSchema):
    topics: CameraTopics
    width: Annotated[Integer, Field(ge=1)]
    height: Annotated[Integer, Field(ge=1)]
    intrinsics: Intrinsics
    depth_range: vector(2)  # metres; depth outside is dropped
    pose_in_cell: Pose  # the optical frame (z forward, x right, y down) in the cell frame

    @field_validator("depth_range")
    @classmethod
    def _near_before_far(cls, depth_range: tuple[float, ...]) -> tuple[float, ...]:
        near, far = depth_range
        if not 0 < near < far:
            raise key_error(f"expected 0 < near < far, got [{near:g}, {far:g}]")
        return depth_range


class Box(ConfigSchema):
    min: vector(3)
    max: vector(3)

    @model_validator(mode="after")
    def _not_empty(self) -> Box:
        if any(high <= low for low, high in zip(self.min, self.max)):
            raise key_error(f"must exceed min on every axis: min {list(self.min)}, max {list(self.max)}", "max")
        return self


class SafetyLimits(ConfigSchema):
    """The cell file's `safety:` limits, the one source of both safety layers' (control/safety.py).

    trajectory_node checks every sample of a planned motion against them, the driver every command.
    """

    max_step_rad: vector(len(ARM_JOINTS), Positive)  # per control period, one per ARM_JOINTS entry
    limit_tolerance_rad: NonNegative  # beyond a joint limit by less: clamped; by more: refused
    dynamics_margin: NonNegative  # velocity, acceleration and jerk may exceed the cell's limits by this fraction
    min_arm_distance_m: NonNegative  # between any link capsule of one arm and any of the other
    tool_floor_margin_m: NonNegative  # the tools stay this high above the table
    gripper_radius_m: Positive  # the capsule covering the fingers
    joint_state_timeout_s: Positive  # older joint states: hold
    # The command watchdog, and the gap G beyond which a command is judged as a motion from rest
    # (one value for trajectory_node and the driver, so both see the same stream the same way).
    command_timeout_s: Positive


class SafetySection(SafetyLimits):
    workspace: Box  # the tools stay inside; it lies inside the policy's scene box


class CellFile(ConfigSchema):
    name: Name
    urdf: Name  # one arm; absolute, or relative to the cell file's folder, else to the package share root
    arms: ArmsSection
    joint_limits: PerJoint[JointLimit]  # shared by both arms
    home: vector(len(ARM_JOINTS))  # joint configuration of one arm
    cameras: dict[str, CameraSection]
    workspace: Box  # the policy's scene box: its point cloud crop and virtual views
    safety: SafetySection

    @field_validator("cameras")
    @classmethod
    def _some_camera(cls, cameras: dict[str, CameraSection]) -> dict[str, CameraSection]:
        if not cameras:
            raise key_error("at least one camera is required")
        return cameras

    @model_validator(mode="after")
    def _consistent(self) -> CellFile:
        limits = [getattr(self.joint_limits, joint) for joint in ARM_JOINTS]
        if any(not limit.lower <= q <= limit.upper for q, limit in zip(self.home, limits)):
            raise key_error(f"{list(self.home)} is outside the joint limits", "home")
        for side in ARM_SIDES:
            for joint, limit in zip(ARM_JOINTS, limits):
                _check_servo_range(getattr(getattr(self.arms, side).servo_calibration, joint), joint, limit,
                                   f"arms.{side}.servo_calibration.{joint}")
        scene, box = self.workspace, self.safety.workspace
        if np.any(np.less(box.min, scene.min)) or np.any(np.greater(box.max, scene.max)):
            # Outside the scene box the policy sees nothing: it could never have put a tool there.
            raise key_error(f"must lie inside the scene box (workspace: min {list(scene.min)}, max {list(scene.max)}), "
                            f"got min {list(box.min)}, max {list(box.max)}", "safety.workspace")
        return self


def _check_servo_range(calibration: ServoCalibration, joint: str, limit: JointLimit, key: str) -> None:
    # The joint limits must map into what the servo can reach, or a limit-respecting command could
    # still ask a servo for an angle it cannot take.
    low, high = sorted(calibration.joint_to_servo_deg(np.array([limit.lower, limit.upper])))
    servo_low, servo_high = SERVO_RANGE_DEG[joint]
    if low < servo_low - 1e-6 or high > servo_high + 1e-6:
        raise key_error(
            f"joint limits [{limit.lower:g}, {limit.upper:g}] rad map to servo angles "
            f"[{low:.2f}, {high:.2f}] deg, outside the servo's range [{servo_low:g}, {servo_high:g}]; "
            f"narrow joint_limits.{joint} or fix the calibration", key)
