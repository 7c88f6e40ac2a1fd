"""Joint angle <-> servo angle of one DoFbot joint, from the per-arm calibration in the cell file.

servo_deg = zero_deg + sign * gain * degrees(joint_rad). The sign absorbs a servo mounted the
other way round, zero_deg the servo angle at the URDF's joint zero, and gain the gripper's
linkage ratio (1 for the arm joints).
"""

from __future__ import annotations

import numpy as np
from pydantic import field_validator

from pa_bicoop_ros.configuration import ConfigSchema, Integer, Number, Positive, key_error

# What each servo can physically reach (docs/dofbot-arm.md): servos 1-4 and the gripper 0..180
# degrees, the wrist-roll servo 0..270.
SERVO_RANGE_DEG: dict[str, tuple[float, float]] = {
    "arm_joint1": (0.0, 180.0),
    "arm_joint2": (0.0, 180.0),
    "arm_joint3": (0.0, 180.0),
    "arm_joint4": (0.0, 180.0),
    "arm_joint5": (0.0, 270.0),
    "grip_joint": (0.0, 180.0),
}


class ServoCalibration(ConfigSchema):
    """One joint's entry of an arm's `servo_calibration:` in the cell file."""

    sign: Integer
    zero_deg: Number
    gain: Positive = 1.0

    @field_validator("sign")
    @classmethod
    def _unit_sign(cls, sign: int) -> int:
        if sign not in (-1, 1):
            raise key_error(f"must be 1 or -1, got {sign}")
        return sign

    def joint_to_servo_deg(self, joint_rad):
        return self.zero_deg + self.sign * self.gain * np.degrees(joint_rad)

    def servo_deg_to_joint(self, servo_deg):
        return np.radians((np.asarray(servo_deg, dtype=np.float64) - self.zero_deg) / (self.sign * self.gain))
