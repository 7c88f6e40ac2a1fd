"""A keyframe (two tool poses + grippers) -> the twelve joint targets of the cell, or a refusal.

Each arm's requested pose is first replaced by the nearest pose the 5-DoF arm can take
(`ArmIK.reachable_pose`: the policy's quaternion may ask for a tool yaw no DoFbot has), then solved
in closed form from the arm's current joints. If that exact approach pitch cannot be reached at
that position (the DoFbot reaches a top-down grasp only 0.12-0.16 m from its base, so a policy a
few centimetres off asks for the impossible), the approach is tilted within the arm's plane by
the smallest angle, in 5-degree steps up to `max_pitch_change_deg`, that makes it reachable; the
position is never changed. The solution reports the tilt used. A roll the wrist cannot take (its range,
-1.54 .. 3.14 rad, leaves a 92-degree gap) is taken turned by pi about the approach axis, last: the
two-finger gripper grasps the same way either way round. Grippers map to the configured open / closed
joint angles. Both arms must solve, or the keyframe is refused as a whole: a keyframe is atomic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pa_bicoop_ros.cell.config import ARM_JOINTS, ARM_SIDES, GRIPPER_INDEX, CellConfig
from pa_bicoop_ros.geometry.rotations import quaternion_to_matrix
from pa_bicoop_ros.geometry.se3 import transform_from_pose
from pa_bicoop_ros.keyframe import BimanualKeyframe
from pa_bicoop_ros.kinematics.cell_model import CellKinematics
from pa_bicoop_ros.kinematics.ik import HALF_TURN_ABOUT_APPROACH, ArmIK, IKResult

_JOINTS_PER_ARM = len(ARM_JOINTS)
DEFAULT_MAX_PITCH_CHANGE_DEG = 30.0
_PITCH_STEP_DEG = 5.0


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
    pitch_change_deg: dict[str, float]  # per arm: how far the approach was tilted to be reachable


class KeyframeSolver:
    def __init__(
        self,
        cell: CellConfig,
        kinematics: CellKinematics,
        grippers: GripperPositions = GripperPositions(),
        max_pitch_change_deg: float = DEFAULT_MAX_PITCH_CHANGE_DEG,
    ) -> None:
        grippers.validate(cell)
        if not 0.0 <= max_pitch_change_deg <= 90.0:
            raise ValueError(f"max_pitch_change_deg must be in [0, 90], got {max_pitch_change_deg}")
        self.grippers = grippers
        self._ik = {side: ArmIK(kinematics, side) for side in ARM_SIDES}
        self._bases = {side: cell.arms[side].base_pose for side in ARM_SIDES}
        steps = np.arange(_PITCH_STEP_DEG, max_pitch_change_deg + 1e-9, _PITCH_STEP_DEG)
        self._pitch_changes = [0.0] + [float(v) for step in steps for v in (step, -step)]

    def solve(self, keyframe: BimanualKeyframe, q_current: np.ndarray) -> KeyframeSolution:
        """Joint targets for both arms, starting from the cell's current joints (12,)."""
        q_current = np.asarray(q_current, dtype=np.float64)
        target = np.empty(len(ARM_SIDES) * _JOINTS_PER_ARM)
        results, tilts = {}, {}
        for index, side in enumerate(ARM_SIDES):
            arm = slice(index * _JOINTS_PER_ARM, (index + 1) * _JOINTS_PER_ARM)
            request = keyframe.arm(side)
            ik = self._ik[side]
            pose = ik.reachable_pose(transform_from_pose(request.position, request.quaternion_xyzw), q_current[arm])
            result, tilt = self._solve_nearest_approach(side, pose, q_current[arm])
            if not result.success:
                raise KeyframeRefused(f"{side} arm: {result.reason}")
            target[arm] = result.q
            tilts[side] = tilt
            target[arm.start + GRIPPER_INDEX] = (
                self.grippers.closed_rad if request.gripper_closed else self.grippers.open_rad
            )
            results[side] = result
        return KeyframeSolution(target=target, ik=results, pitch_change_deg=tilts)

    def _solve_nearest_approach(self, side: str, pose: np.ndarray, q_arm: np.ndarray) -> tuple[IKResult, float]:
        """The first solvable approach among the requested one and ever larger in-plane tilts; then,
        only where the wrist roll's range alone stood in the way, the same among the grasp turned by
        pi (the turn changes that joint only). A failure is the requested approach's."""
        base = self._bases[side]
        radial = pose[:3, 3] - base[:3, 3]
        radial -= base[:3, 2] * (radial @ base[:3, 2])  # its horizontal part, in the base's frame
        normal = np.cross(base[:3, 2], radial)
        length = np.linalg.norm(normal)
        # A target on the base axis has no plane to tilt in: only the requested approach is tried.
        changes = self._pitch_changes if length > 1e-6 else [0.0]
        first, roll_blocked = None, False
        for grasp in (pose, pose @ HALF_TURN_ABOUT_APPROACH):
            for change in changes:
                tilted = grasp.copy()
                if change:
                    tilted[:3, :3] = _rotation_about(normal / length, np.radians(change)) @ grasp[:3, :3]
                result = self._ik[side].solve(tilted, q_arm)
                if result.success:
                    return result, change
                first = first or result
                roll_blocked |= result.wrist_roll_out_of_range
            if not roll_blocked:
                break
        return first, 0.0


def _rotation_about(axis: np.ndarray, angle: float) -> np.ndarray:
    """The rotation by `angle` (rad) about the unit `axis`."""
    return quaternion_to_matrix(np.append(axis * np.sin(angle / 2), np.cos(angle / 2)))
