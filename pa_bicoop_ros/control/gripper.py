"""The gripper sequencing rule: a gripper opens before its arm leaves and closes after it arrives.

A keyframe moves both arms and may change either gripper. Moving an arm while its gripper closes
would grasp on the way (missing the object or dragging it), and moving while it opens would drop
the object anywhere along the path. So one keyframe becomes up to three phases, each a
synchronised state-to-state motion of all twelve cell joints (left arm 6, right arm 6):

1. release (only if a gripper opens): the opening grippers open; everything else holds.
2. move: all ten arm joints go to their targets together; the closing grippers hold, the others
   go to their targets (a gripper that neither opens nor closes only corrects within tolerance).
3. grasp (only if a gripper closes): the closing grippers close; everything else holds.

"Holds" means "is brought to rest where it is": at rest it stays exactly put, and when a new
keyframe arrives mid-motion it brakes (time-optimally) instead of being yanked back. Both arms
share every phase, so they still start and arrive together. Gripper angles grow towards closed
(grip_joint: 0 open, about 1.57 closed).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pa_bicoop_ros.cell.config import ARM_JOINTS, ARM_SIDES, GRIPPER_INDEX

CELL_DOFS = len(ARM_SIDES) * len(ARM_JOINTS)
# Index of each gripper in the cell's 12-vector, and which entries are arm joints.
GRIPPER_DOFS = np.array([arm * len(ARM_JOINTS) + GRIPPER_INDEX for arm in range(len(ARM_SIDES))])
ARM_JOINT_DOFS = np.ones(CELL_DOFS, dtype=bool)
ARM_JOINT_DOFS[GRIPPER_DOFS] = False

# A gripper target this close to the gripper's position (radians) is no change of state.
GRIPPER_CHANGE_TOLERANCE = 0.02

RELEASE, MOVE, GRASP = "release", "move", "grasp"


@dataclass(frozen=True, eq=False)
class PhaseGoal:
    """One phase of a keyframe: which of the twelve joints go to `target`, and which hold."""

    name: str
    target: np.ndarray  # (12,) the keyframe's joint targets, for the joints that move
    hold: np.ndarray  # (12,) bool: brought to rest where they are instead of moving


def sequence_keyframe(
    position: np.ndarray, target: np.ndarray, tolerance: float = GRIPPER_CHANGE_TOLERANCE
) -> list[PhaseGoal]:
    """The phases that take the cell from joint `position` to `target` (both (12,), cell order)."""
    gripper_position, gripper_target = position[GRIPPER_DOFS], target[GRIPPER_DOFS]
    opening = GRIPPER_DOFS[gripper_target < gripper_position - tolerance]
    closing = GRIPPER_DOFS[gripper_target > gripper_position + tolerance]
    phases = []
    if opening.size:
        phases.append(PhaseGoal(RELEASE, target, hold=_all_but(opening)))
    move_hold = np.zeros(CELL_DOFS, dtype=bool)
    move_hold[closing] = True
    phases.append(PhaseGoal(MOVE, target, hold=move_hold))
    if closing.size:
        phases.append(PhaseGoal(GRASP, target, hold=_all_but(closing)))
    return phases


def _all_but(moving: np.ndarray) -> np.ndarray:
    hold = np.ones(CELL_DOFS, dtype=bool)
    hold[moving] = False
    return hold
