"""One arm's tool offset and base pose, fitted to its gripping point touched on known points.

In teach mode a person puts the gripping point (between the fingertips) on points whose cell
coordinates are known (marks on the calibration board or the table) and the arm's joints are read
at each touch. The cell model then says where the wrist-pitch axis was and which way the arm axis
pointed beyond it (the tool lies on that axis); what it does not know is how far along it the
gripping point is, nor exactly where the base stands. Fitted, by least squares over all touches:
the tool offset d (past the wrist-pitch axis) and a correction of the base pose by a yaw about the
cell's z axis and a translation (the table is taken as level: roll and pitch stay as in the cell).

The shoulder height is not fitted: it moves every touch along the base's z axis exactly as the
base height does; it stays what the cell file says and the base height absorbs any error in it.

The tool offset separates from the base position only if the arm axis points in different
directions at the touches: touch with the gripper tilted differently each time (steep and
shallow approaches, several base angles), at six or more points spread over the reach.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import pinocchio as pin

from pa_bicoop_ros.kinematics.cell_model import TOOL_LINK, CellKinematics

MIN_TOUCHES = 3
# Gauss-Newton stops when the step is this small (radians and metres alike).
_CONVERGED = 1e-10
_MAX_ITERATIONS = 50
# Worse conditioned than this: the touches do not pin the fit down.
_MAX_CONDITION = 1e8
# Distance check between the model's own tool point and the one on the wrist axis.
_ON_AXIS_TOLERANCE_M = 1e-9
_WRIST_PITCH_JOINT = "arm_joint4"


@dataclass(frozen=True)
class Touch:
    point: np.ndarray  # (3,) the known point in the cell frame
    q: np.ndarray  # (6,) the arm's joints (ARM_JOINTS order) with its gripping point on it


@dataclass(frozen=True, eq=False)
class ArmFit:
    tool_offset_m: float  # gripping point past the wrist-pitch axis
    base_pose: np.ndarray  # 4x4, the arm's base_link in the cell frame
    residuals_m: np.ndarray  # (n,) distance of each touch from its point after the fit


def fit_arm(kinematics: CellKinematics, side: str, touches: Sequence[Touch]) -> ArmFit:
    """The tool offset and base pose that best put the gripping point on every touched point."""
    if len(touches) < MIN_TOUCHES:
        raise ValueError(f"{side} arm: a fit needs at least {MIN_TOUCHES} touches, got {len(touches)}")
    points = np.array([np.asarray(touch.point, dtype=np.float64) for touch in touches])
    if points.shape[1:] != (3,) or not np.all(np.isfinite(points)):
        raise ValueError(f"{side} arm: every touched point must be 3 finite coordinates")
    wrists, axes, offset = _wrist_axes(kinematics, side, touches)
    # theta = (yaw, tx, ty, tz, d): point_i = Rz(yaw) (wrist_i + d axis_i) + t.
    theta = np.array([0.0, 0.0, 0.0, 0.0, offset])
    for _ in range(_MAX_ITERATIONS):
        residuals, jacobian = _residuals(theta, wrists, axes, points)
        normal = jacobian.T @ jacobian
        if np.linalg.cond(normal) > _MAX_CONDITION:
            raise ValueError(
                f"{side} arm: the touches do not determine tool offset and base pose: touch with the "
                "gripper tilted differently each time, at points spread over the reach")
        step = np.linalg.solve(normal, -jacobian.T @ residuals)
        theta += step
        if np.max(np.abs(step)) < _CONVERGED:
            break
    residuals, _ = _residuals(theta, wrists, axes, points)
    correction = np.eye(4)
    correction[:3, :3] = _yaw(theta[0])
    correction[:3, 3] = theta[1:4]
    base_pose = correction @ kinematics.cell.arms[side].base_pose
    return ArmFit(float(theta[4]), base_pose, np.linalg.norm(residuals.reshape(-1, 3), axis=1))


def _wrist_axes(kinematics: CellKinematics, side: str, touches: Sequence[Touch]) -> tuple[np.ndarray, np.ndarray,
                                                                                          float]:
    """Per touch the wrist-pitch axis's position and the arm axis beyond it (cell frame, the cell's
    base pose), and the model's present tool offset."""
    model, data = kinematics.model, kinematics.model.createData()
    arm = kinematics.cell.arms[side]
    wrist_joint = model.getJointId(arm.frame(_WRIST_PITCH_JOINT))
    tool_frame = model.getFrameId(arm.frame(TOOL_LINK))
    wrists, axes, offsets = [], [], []
    for touch in touches:
        q = kinematics.configuration(touch.q, kinematics.cell.home) if side == "left" else \
            kinematics.configuration(kinematics.cell.home, touch.q)
        pin.forwardKinematics(model, data, q)
        wrist = data.oMi[wrist_joint]
        tool = pin.updateFramePlacement(model, data, tool_frame).translation
        axis = wrist.rotation[:, 2]
        offset = float(axis @ (tool - wrist.translation))
        if np.linalg.norm(wrist.translation + offset * axis - tool) > _ON_AXIS_TOLERANCE_M:
            raise ValueError(f"{side} arm: the URDF's tool point is not on the arm axis past the wrist pitch")
        wrists.append(wrist.translation.copy())
        axes.append(axis.copy())
        offsets.append(offset)
    return np.array(wrists), np.array(axes), float(np.mean(offsets))


def _yaw(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _residuals(theta: np.ndarray, wrists: np.ndarray, axes: np.ndarray, points: np.ndarray):
    """Stacked (3n,) residuals and their (3n, 5) Jacobian in theta."""
    yaw, translation, offset = theta[0], theta[1:4], theta[4]
    rotation = _yaw(yaw)
    d_rotation = np.array([[-np.sin(yaw), -np.cos(yaw), 0.0], [np.cos(yaw), -np.sin(yaw), 0.0], [0.0, 0.0, 0.0]])
    tips = wrists + offset * axes
    residuals = tips @ rotation.T + translation - points
    jacobian = np.zeros((len(points), 3, 5))
    jacobian[:, :, 0] = tips @ d_rotation.T
    jacobian[:, :, 1:4] = np.eye(3)
    jacobian[:, :, 4] = axes @ rotation.T
    return residuals.reshape(-1), jacobian.reshape(-1, 5)
