"""The action labels of a demonstration's keyframes, from forward kinematics of the recorded joints.

Keyframe j is observed at its observation frame (the previous keyframe, or the first frame for
j = 0) and its action is the state at its own frame:

* both arms' tool poses in the cell frame C_bc (CellKinematics of the recorded joint positions);
* gripper closed flags (keyframes.gripper_closed_states of the recorded grip_joint);
* ignore_collisions: always False. Whether the planner may ignore collisions is not observable in
  joint states; False is the safe value (the planner keeps checking);
* xi (roles.label_roles) and, for the auxiliary arm, the paper's C_pc labels: its Euler angles
  relative to the primary's (geometry.frames.auxiliary_euler_to_primary, RVT convention, degrees)
  and its exact SE(3) pose in the primary's tool frame.

The auxiliary arm's per-view 2D offsets are not labels of the dataset: they depend on the virtual
views the renderer draws and on the augmentation applied to each sample, so the trainer computes them
(geometry.frames.offsets_from_points) after augmenting.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pa_bicoop_ros.cell.config import ARM_JOINTS, ARM_SIDES
from pa_bicoop_ros.geometry.frames import auxiliary_euler_to_primary, auxiliary_pose_in_primary
from pa_bicoop_ros.geometry.rotations import matrix_to_euler
from pa_bicoop_ros.kinematics.cell_model import CellKinematics


@dataclass(frozen=True, eq=False)
class KeyframeActions:
    """The labels of K keyframes; arm axes are (left, right)."""

    tool_poses: np.ndarray  # (K, 2, 4, 4) target tool poses in the cell frame
    gripper_closed: np.ndarray  # (K, 2) bool
    ignore_collisions: np.ndarray  # (K, 2) bool, all False (not observable)
    primary: np.ndarray  # (K,) int, 0 = left arm primary, 1 = right
    auxiliary_euler_pc_deg: np.ndarray  # (K, 3) auxiliary rotation relative to the primary, [0, 360)
    auxiliary_pose_pc: np.ndarray  # (K, 4, 4) auxiliary tool pose in the primary's tool frame


def tool_poses_per_frame(kinematics: CellKinematics, positions: np.ndarray) -> np.ndarray:
    """(n, 2, 4, 4) tool poses of both arms in the cell frame from cell joint positions (n, 12)."""
    joints = len(ARM_JOINTS)
    poses = np.empty((len(positions), len(ARM_SIDES), 4, 4))
    for frame, q in enumerate(np.asarray(positions, dtype=np.float64)):
        by_side = kinematics.tool_poses(q[:joints], q[joints:])
        poses[frame] = [by_side[side] for side in ARM_SIDES]
    return poses


def keyframe_actions(
    keyframe_frames: np.ndarray,
    tool_poses: np.ndarray,
    gripper_closed: np.ndarray,
    primary: np.ndarray,
) -> KeyframeActions:
    """Labels at the keyframes' frames from per-frame tool poses (n, 2, 4, 4) and closed flags (n, 2)."""
    frames = np.asarray(keyframe_frames, dtype=np.intp)
    primary = np.asarray(primary, dtype=np.int64)
    poses = tool_poses[frames]
    rows = np.arange(len(frames))
    primary_poses, auxiliary_poses = poses[rows, primary], poses[rows, 1 - primary]
    auxiliary_euler = auxiliary_euler_to_primary(
        matrix_to_euler(primary_poses[:, :3, :3]), matrix_to_euler(auxiliary_poses[:, :3, :3])
    )
    return KeyframeActions(
        tool_poses=poses,
        gripper_closed=np.asarray(gripper_closed, dtype=bool)[frames],
        ignore_collisions=np.zeros((len(frames), len(ARM_SIDES)), dtype=bool),
        primary=primary,
        auxiliary_euler_pc_deg=auxiliary_euler,
        auxiliary_pose_pc=auxiliary_pose_in_primary(primary_poses, auxiliary_poses),
    )
