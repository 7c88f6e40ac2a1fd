"""Left-right mirror augmentation: a demonstration seen in the mirror y -> -y, arms swapped.

The shipped cell is symmetric about its xz plane: the arms stand at y = +-0.16 m with the same
orientation and the camera looks along -x from y = 0. Mirroring a sample then gives another valid
demonstration of the same task: the point cloud reflected (y -> -y), the left arm's target and
gripper become the right arm's (each pose conjugated by the reflection M, T' = M T M, a proper
rigid pose), the proprioception swapped between the arms with the joints that turn about a mirrored
axis negated, xi flipped, and "left" and "right" swapped in the instruction. xi is flipped only
where the demonstration decided it (data/roles.py): a tie's label is the rule's default arm in the
mirrored demonstration too, so a symmetric task's two near-identical scenes, one mirrored, are not
given opposite roles.

Why: every task draws which arm acts first (handover_item, put_item_in_bin) or is symmetric
(lift_tray, push_box), yet 20 demonstrations per task give the two sides unequal counts (15 and 5
in the suite's data), and the policy's first keyframe was wrong on the rarer side in closed loop
(models/pa_bicoop_cpu.md, #15). Mirroring makes both sides equally common.

A cell is mirrored only when it is symmetric: `CellMirror.from_kinematics` finds the joint signs
with FK_right(s * q) = M FK_left(q) M on random configurations, and refuses (naming what breaks the
symmetry) when no sign pattern holds or when a camera is off the mirror plane.

The two-finger gripper grasps the same way turned by pi about its approach axis (the tool z axis),
so each mirrored target may take either of its two half-turns. The mirror takes the one nearer (in
rotation angle) to the target of the same arm in the unmirrored sample: on a symmetric task that is
the roll the demonstrations give that arm in that scene. The experts' roll conventions are not
mirror-symmetric: on lift_tray both arms grasp with the tool x axis along +y, so the plain
reflection gave the right arm's mirrored targets rolls half a turn from every recorded one (81 of
ds5's 100 lift_tray samples), and the same scene two labels 180 deg apart. A half-turn the arm's
wrist cannot take (its range is -1.54 .. 3.14 rad, not symmetric) is never picked; a target
reachable neither way stays as reflected. The mirrored proprioception may leave that joint's
range; it is an input only.
"""

from __future__ import annotations

import dataclasses
import itertools
import re

import numpy as np

from pa_bicoop_ros.cell.config import ARM_JOINTS, ARM_SIDES, CellConfig
from pa_bicoop_ros.data.dataset import KeyframeSample
from pa_bicoop_ros.errors import InputError
from pa_bicoop_ros.geometry.frames import auxiliary_euler_to_primary, auxiliary_pose_in_primary
from pa_bicoop_ros.geometry.rotations import matrix_to_euler
from pa_bicoop_ros.kinematics.cell_model import CellKinematics
from pa_bicoop_ros.kinematics.ik import HALF_TURN_ABOUT_APPROACH, ArmIK

MIRROR = np.diag([1.0, -1.0, 1.0, 1.0])  # the reflection y -> -y, homogeneous
_SIDE_WORDS = re.compile(r"\b(left|right)\b", re.IGNORECASE)
_CHECK_CONFIGURATIONS = 32
_TOLERANCE_M = 1e-6
_CAMERA_TOLERANCE_M = 0.005  # a camera this close to the mirror plane counts as on it


class CellNotSymmetric(InputError):
    """Mirror augmentation asked for on a cell that is not mirror-symmetric."""


class CellMirror:
    def __init__(self, joint_signs: np.ndarray, kinematics: CellKinematics, home: np.ndarray) -> None:
        self.joint_signs = joint_signs  # (6,) per arm joint (ARM_JOINTS order): +1 kept, -1 negated in the mirror
        self._ik = {side: ArmIK(kinematics, side) for side in ARM_SIDES}
        self._home = home

    @classmethod
    def from_kinematics(cls, cell: CellConfig, kinematics: CellKinematics) -> "CellMirror":
        for name, camera in cell.cameras.items():
            y = float(camera.pose_in_cell[1, 3])
            if abs(y) > _CAMERA_TOLERANCE_M:
                raise CellNotSymmetric(
                    f"mirror augmentation: camera {name!r} is at y = {y:.3f} m, off the mirror plane y = 0")
        generator = np.random.default_rng(0)
        shape = (_CHECK_CONFIGURATIONS, len(ARM_JOINTS))
        configurations = generator.uniform(cell.lower_limits, cell.upper_limits, shape)
        expected = [MIRROR @ kinematics.tool_pose("left", q) @ MIRROR for q in configurations]
        for signs in itertools.product((1.0, -1.0), repeat=len(ARM_JOINTS)):
            signs = np.array(signs)
            if all(np.abs(kinematics.tool_pose("right", signs * q) - pose).max() < _TOLERANCE_M
                   for q, pose in zip(configurations, expected)):
                return cls(signs, kinematics, cell.home)
        raise CellNotSymmetric("mirror augmentation: no joint sign pattern maps the left arm onto the mirrored right "
                               "arm (check the arms' base poses: they must mirror each other in y)")

    def _grasp_like(self, side: str, pose: np.ndarray, reference: np.ndarray) -> np.ndarray:
        """Of `pose` and the same grasp turned by pi about its approach axis, the reachable one nearer
        in rotation to `reference` (this arm's unmirrored target); `pose` if neither is reachable."""
        candidates = [candidate for candidate in (pose, pose @ HALF_TURN_ABOUT_APPROACH)
                      if self._ik[side].solve(candidate, self._home).success]
        # trace(R_ref^T R) grows as the angle between the rotations shrinks.
        return max(candidates, key=lambda candidate: np.trace(reference[:3, :3].T @ candidate[:3, :3]), default=pose)

    def mirror(self, sample: KeyframeSample) -> KeyframeSample:
        """The sample as the mirrored cell would have recorded it (see the module notes)."""
        points = sample.points.copy()
        points[:, 1] = -points[:, 1]
        joints = len(ARM_JOINTS)
        left, right = sample.proprioception[:joints], sample.proprioception[joints:]
        proprioception = np.concatenate([self.joint_signs * right, self.joint_signs * left])
        tool_poses = np.stack([self._grasp_like(side, MIRROR @ pose @ MIRROR, reference)
                               for side, pose, reference in zip(ARM_SIDES, sample.tool_poses[::-1], sample.tool_poses)])
        # A label the demonstration decided is mirrored with it; a tie's default is the default there too.
        primary = sample.primary if sample.role_source == "default" else 1 - sample.primary
        primary_pose, auxiliary_pose = tool_poses[primary], tool_poses[1 - primary]
        return dataclasses.replace(
            sample,
            points=points,
            proprioception=proprioception.astype(sample.proprioception.dtype),
            instruction=mirrored_instruction(sample.instruction),
            tool_poses=tool_poses,
            gripper_closed=sample.gripper_closed[::-1].copy(),
            ignore_collisions=sample.ignore_collisions[::-1].copy(),
            primary=primary,
            auxiliary_euler_pc_deg=auxiliary_euler_to_primary(
                matrix_to_euler(primary_pose[:3, :3]), matrix_to_euler(auxiliary_pose[:3, :3])),
            auxiliary_pose_pc=auxiliary_pose_in_primary(primary_pose, auxiliary_pose),
        )


def mirrored_instruction(instruction: str) -> str:
    """'left' and 'right' swapped, as whole words, keeping their case."""
    def swap(match: re.Match) -> str:
        word = match.group(0)
        other = ARM_SIDES[1 - ARM_SIDES.index(word.lower())]
        return other.capitalize() if word[0].isupper() else other
    return _SIDE_WORDS.sub(swap, instruction)
