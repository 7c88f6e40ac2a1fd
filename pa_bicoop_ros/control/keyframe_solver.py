"""A keyframe (two tool poses + grippers) -> the twelve joint targets of the cell, or a refusal.

Each arm's requested pose is first replaced by the nearest pose the 5-DoF arm can take
(`ArmIK.reachable_pose`: the policy's quaternion may ask for a tool yaw no DoFbot has), then solved
in closed form from the arm's current joints. Grippers map to the configured open / closed joint
angles. Both arms must solve, or the keyframe is refused as a whole: a keyframe is atomic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pa_bicoop_ros.cell.config import ARM_JOINTS, ARM_SIDES, GRIPPER_INDEX, CellConfig
from pa_bicoop_ros.geometry.se3 import transform_from_pose
from pa_bicoop_ros.keyframe import BimanualKeyframe
from pa_bicoop_ros.kinematics.cell_model import CellKinematics
from pa_bicoop_ros.kinematics.ik import ArmIK, IKResult

_JOINTS_PER_ARM = len(ARM_JOINTS)


@dataclass(frozen=True)
class GripperPositions:
    """grip_joint angles (rad) commanded for an open and a closed gripper."""

    open_rad: float = 0.0
    closed_rad: float = 1.35  # short of the 1.5707 stop: the fingers meet an object before the end

    def validate(self, cell: CellConfig) -> None:
        lower, upper = cell.lower_limits[GRIPPER_INDEX], cell.upper_limits[GRIPPER_INDEX]
        for name, value in (("open", self.open_rad), ("closed", self.closed_rad)):
            if not lower <= value <= upper:
                raise ValueError(f"gripper {name} position {value} rad is outside the limits [{lower}, {upper}]")


class KeyframeRefused(ValueError):
    """The keyframe cannot be executed; the message names the arm and the reason."""


@dataclass(frozen=True, eq=False)
class KeyframeSolution:
    target: np.ndarray  # (12,) cell joint order
    ik: dict[str, IKResult]


class KeyframeSolver:
    def __init__(self, cell: CellConfig, kinematics: CellKinematics, grippers: GripperPositions = GripperPositions()) -> None:
        grippers.validate(cell)
        self.grippers = grippers
        self._ik = {side: ArmIK(kinematics, side) for side in ARM_SIDES}

    def solve(self, keyframe: BimanualKeyframe, q_current: np.ndarray) -> KeyframeSolution:
        """Joint targets for both arms, starting from the cell's current joints (12,)."""
        q_current = np.asarray(q_current, dtype=np.float64)
        target = np.empty(len(ARM_SIDES) * _JOINTS_PER_ARM)
        results = {}
        for index, side in enumerate(ARM_SIDES):
            arm = slice(index * _JOINTS_PER_ARM, (index + 1) * _JOINTS_PER_ARM)
            request = keyframe.arm(side)
            ik = self._ik[side]
            pose = ik.reachable_pose(transform_from_pose(request.position, request.quaternion_xyzw), q_current[arm])
            result = ik.solve(pose, q_current[arm])
            if not result.success:
                raise KeyframeRefused(f"{side} arm: {result.reason}")
            target[arm] = result.q
            target[arm.start + GRIPPER_INDEX] = (
                self.grippers.closed_rad if request.gripper_closed else self.grippers.open_rad
            )
            results[side] = result
        return KeyframeSolution(target=target, ik=results)
