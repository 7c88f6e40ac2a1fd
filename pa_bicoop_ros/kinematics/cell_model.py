"""Pinocchio model of the whole cell (both arms in the cell frame C_bc): forward kinematics, Jacobians.

The configuration vector of the model is the cell's twelve joints in `CellConfig.joint_names`
order (left arm, then right; each arm_joint1..5 then grip_joint). All joints are revolute, so the
Pinocchio configuration is exactly that vector.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from pa_bicoop_ros.cell.config import ARM_JOINTS, ARM_SIDES, CellConfig
from pa_bicoop_ros.kinematics.cell_urdf import build_cell_urdf

TOOL_LINK = "tool"


class CellKinematics:
    """Forward kinematics of both DoFbots' tool frames (the gripping points) in the cell frame."""

    def __init__(self, cell: CellConfig) -> None:
        self.cell = cell
        self.urdf = build_cell_urdf(cell)
        self.model = pin.buildModelFromXML(self.urdf)
        self.data = self.model.createData()
        # Map the cell's joint order onto Pinocchio's (which follows the kinematic tree).
        self._q_index = np.array(
            [self.model.joints[self.model.getJointId(name)].idx_q for name in cell.joint_names]
        )
        if self.model.nq != len(cell.joint_names):
            raise ValueError(f"the cell model has {self.model.nq} coordinates, expected {len(cell.joint_names)}")
        self.tool_frame_ids = {
            side: self.model.getFrameId(cell.arms[side].frame(TOOL_LINK)) for side in ARM_SIDES
        }

    def configuration(self, q_left: np.ndarray, q_right: np.ndarray) -> np.ndarray:
        """Pinocchio's configuration vector from per-arm joint vectors (6 each)."""
        cell_q = np.concatenate([_arm_vector(q_left, "left"), _arm_vector(q_right, "right")])
        q = np.empty(self.model.nq)
        q[self._q_index] = cell_q
        return q

    def tool_poses(self, q_left: np.ndarray, q_right: np.ndarray) -> dict[str, np.ndarray]:
        """4x4 pose of each arm's tool frame in the cell frame."""
        q = self.configuration(q_left, q_right)
        pin.forwardKinematics(self.model, self.data, q)
        poses = {}
        for side, frame_id in self.tool_frame_ids.items():
            placement = pin.updateFramePlacement(self.model, self.data, frame_id)
            poses[side] = placement.homogeneous.copy()
        return poses

    def home_tool_poses(self) -> dict[str, np.ndarray]:
        return self.tool_poses(self.cell.home, self.cell.home)

    def arm_joint_ids(self, side: str) -> tuple[int, ...]:
        """Pinocchio joint ids of one arm's joints, in ARM_JOINTS order."""
        return tuple(self.model.getJointId(name) for name in self.cell.arms[side].joint_names)

    def tool_pose(self, side: str, q_arm: np.ndarray) -> np.ndarray:
        """4x4 pose of one arm's tool frame in the cell frame (the other arm does not affect it)."""
        q = self._one_arm_configuration(side, q_arm)
        pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, self.tool_frame_ids[side]).homogeneous.copy()

    def tool_jacobian(self, side: str, q_arm: np.ndarray) -> np.ndarray:
        """(6, 6) Jacobian of one arm's tool frame w.r.t. its ARM_JOINTS, rows (linear, angular).

        Expressed in the cell frame at the tool origin (Pinocchio's LOCAL_WORLD_ALIGNED): the first
        three rows are d(tool position in the cell)/dq, the last three the angular velocity in the cell.
        """
        q = self._one_arm_configuration(side, q_arm)
        jacobian = pin.computeFrameJacobian(
            self.model, self.data, q, self.tool_frame_ids[side], pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )
        columns = [self.model.joints[joint_id].idx_v for joint_id in self.arm_joint_ids(side)]
        return jacobian[:, columns]

    def _one_arm_configuration(self, side: str, q_arm: np.ndarray) -> np.ndarray:
        if side not in self.tool_frame_ids:
            raise ValueError(f"unknown arm {side!r}, expected one of {', '.join(ARM_SIDES)}")
        home = self.cell.home
        return self.configuration(q_arm, home) if side == "left" else self.configuration(home, q_arm)


def _arm_vector(q: np.ndarray, side: str) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    if q.shape != (len(ARM_JOINTS),):
        raise ValueError(f"{side} arm: expected {len(ARM_JOINTS)} joint values, got shape {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError(f"{side} arm: joint values must be finite, got {q.tolist()}")
    return q
