"""Joint angles (radians, ARM_JOINTS order) <-> servo angles (degrees, servo ids 1..6) for one arm.

The mapping is the arm's `ServoCalibration` from the cell file (servo angles in the vendor library's
terms: see dofbot_protocol for how they reach the wire). Every joint command is validated here
(finite, within the servo's range) before anything is encoded: a bad value is an error naming the
joint, never clamped at this layer (clamping is the safety layer's decision, not the driver's).
"""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np
from numpy.typing import ArrayLike

from pa_bicoop_ros.cell.config import ARM_JOINTS, ArmConfig
from pa_bicoop_ros.cell.servo_calibration import ServoCalibration
from pa_bicoop_ros.hardware.dofbot_protocol import SERVO_IDS, ServoCommandError, check_servo_angle


class JointServoMap:
    """One arm's calibration: `to_servo_deg` validates and converts a command, `to_joint_rad` a read-back."""

    def __init__(self, calibration: Mapping[str, ServoCalibration], arm_name: str) -> None:
        missing = [joint for joint in ARM_JOINTS if joint not in calibration]
        if missing:
            raise ValueError(f"{arm_name} arm: no servo calibration for {', '.join(missing)}")
        self.arm_name = arm_name
        self._calibration = tuple(calibration[joint] for joint in ARM_JOINTS)

    @classmethod
    def from_arm(cls, arm: ArmConfig) -> "JointServoMap":
        return cls(arm.servo_calibration, arm.side)

    def joint_to_servo_deg(self, joint: str, position_rad: float) -> float:
        """One joint's servo angle, validated (finite, in the servo's range)."""
        if joint not in SERVO_IDS:
            raise ServoCommandError(f"{self.arm_name} arm: unknown joint {joint!r}, not in {ARM_JOINTS}")
        context = f"{self.arm_name} {joint} = {position_rad!r} rad"
        try:
            value = float(position_rad)
        except (TypeError, ValueError):
            raise ServoCommandError(f"{context}: the joint position must be a number") from None
        if not math.isfinite(value):
            raise ServoCommandError(f"{context}: the joint position must be finite")
        servo_deg = float(self._calibration[ARM_JOINTS.index(joint)].joint_to_servo_deg(value))
        return check_servo_angle(SERVO_IDS[joint], servo_deg, context)

    def to_servo_deg(self, positions_rad: ArrayLike) -> np.ndarray:
        """The six servo angles (degrees) of a joint command, every one validated before any is used."""
        positions = np.asarray(positions_rad, dtype=np.float64)
        if positions.shape != (len(ARM_JOINTS),):
            raise ServoCommandError(
                f"{self.arm_name} arm: expected {len(ARM_JOINTS)} joint positions, got shape {positions.shape}"
            )
        return np.array([self.joint_to_servo_deg(joint, float(q)) for joint, q in zip(ARM_JOINTS, positions)])

    def to_joint_rad(self, servo_deg: ArrayLike) -> np.ndarray:
        """The six joint positions (radians) of six servo angles read back."""
        angles = np.asarray(servo_deg, dtype=np.float64)
        if angles.shape != (len(ARM_JOINTS),):
            raise ValueError(f"{self.arm_name} arm: needs {len(ARM_JOINTS)} servo angles, got shape {angles.shape}")
        return np.array([c.servo_deg_to_joint(a) for c, a in zip(self._calibration, angles)])
