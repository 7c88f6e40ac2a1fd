"""sensor_msgs/JointState <-> the joint vectors of the cell's two DoFbot arms.

Both arms share one /joint_states topic; which names belong to which arm is configuration
(``ArmJointNames``, e.g. from a node parameter), never hard-coded in the conversions.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Time
from numpy.typing import ArrayLike
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from pa_bicoop_ros.cell.config import ARM_JOINTS, ARM_SIDES, CellConfig

JOINTS_PER_ARM = len(ARM_JOINTS)  # the arm joints, then the gripper

_NANOSECONDS_PER_SECOND = 1_000_000_000


class JointStateError(ValueError):
    """A JointState that does not describe both arms; the message lists every problem found."""


class ArmJointNames(tuple[str, ...]):
    """The joint names of one arm, in order: arm joints 1..5, then the gripper."""

    def __new__(cls, names: Iterable[str]) -> ArmJointNames:
        joint_names = tuple(names)
        if len(joint_names) != JOINTS_PER_ARM:
            raise ValueError(
                f"an arm has {JOINTS_PER_ARM} joint names, got {len(joint_names)}: {joint_names}"
            )
        if not all(isinstance(name, str) and name for name in joint_names):
            raise ValueError(f"joint names must be non-empty strings, got {joint_names}")
        if len(set(joint_names)) != len(joint_names):
            raise ValueError(f"joint names of one arm must be unique, got {joint_names}")
        return super().__new__(cls, joint_names)

    @classmethod
    def with_prefix(cls, prefix: str) -> ArmJointNames:
        """``prefix`` + arm_joint1..5 and ``prefix`` + grip_joint, the DoFbot URDF's naming."""
        return cls(prefix + joint for joint in ARM_JOINTS)


def cell_joint_names(cell: CellConfig) -> dict[str, ArmJointNames]:
    """Each arm's joint names as the cell file names them, by side."""
    return {side: ArmJointNames(cell.arms[side].joint_names) for side in ARM_SIDES}


# eq=False: the generated __eq__ would compare numpy arrays, which have no single truth value.
@dataclass(frozen=True, eq=False)
class ArmJointState:
    """One arm's joints in ``ArmJointNames`` order, as read-only float64 arrays of shape (6,)."""

    position: np.ndarray
    velocity: np.ndarray | None  # None when the message carries no velocities
    effort: np.ndarray | None  # None when the message carries no efforts


@dataclass(frozen=True, eq=False)
class BimanualJointState:
    """Both arms from one JointState message."""

    left: ArmJointState
    right: ArmJointState
    stamp_ns: int
    # Joints in the message that belong to neither arm (a real /joint_states may carry others);
    # reported for diagnostics, never used.
    unknown_names: tuple[str, ...]


def joint_state_to_arms(
    msg: JointState,
    left_names: ArmJointNames,
    right_names: ArmJointNames,
    require_velocity: bool = False,
) -> BimanualJointState:
    """Split one JointState into the two arms' joint vectors, in any message order.

    Raises JointStateError listing every problem at once: missing or duplicated arm joints,
    field lengths that are neither 0 nor len(name) (position may not be empty), non-finite
    values of the arms' joints, and an empty velocity when ``require_velocity``. Joints of
    neither arm are not checked, only listed in ``unknown_names``.
    """
    _require_disjoint(left_names, right_names)
    names = list(msg.name)
    index_of = {name: index for index, name in enumerate(names)}
    cell_names = (*left_names, *right_names)
    problems: list[str] = []

    if len(index_of) != len(names):
        duplicated = [name for name in cell_names if names.count(name) > 1]
        if duplicated:
            problems.append(f"duplicate joint names: {', '.join(duplicated)}")
    for side, arm_names in (("left", left_names), ("right", right_names)):
        missing = [name for name in arm_names if name not in index_of]
        if missing:
            problems.append(f"{side} arm joints missing: {', '.join(missing)}")

    position = _field_values("position", msg.position, len(names), problems, may_be_empty=False)
    velocity = _field_values("velocity", msg.velocity, len(names), problems)
    effort = _field_values("effort", msg.effort, len(names), problems)
    if require_velocity and len(msg.velocity) == 0:
        problems.append("velocity is empty but required")

    present_names = [name for name in cell_names if name in index_of]
    present_indices = np.array([index_of[name] for name in present_names], dtype=np.intp)
    for field, values in (("position", position), ("velocity", velocity), ("effort", effort)):
        if values.size:  # empty: absent, or already reported as the wrong length
            problems.extend(_nonfinite_problems(field, values[present_indices], present_names))
    if problems:
        raise JointStateError("invalid JointState: " + "; ".join(problems))

    def arm_state(arm_names: ArmJointNames) -> ArmJointState:
        indices = np.array([index_of[name] for name in arm_names], dtype=np.intp)
        return ArmJointState(
            position=_read_only_take(position, indices),
            velocity=_read_only_take(velocity, indices) if velocity.size else None,
            effort=_read_only_take(effort, indices) if effort.size else None,
        )

    cell_name_set = set(cell_names)
    stamp = msg.header.stamp
    return BimanualJointState(
        left=arm_state(left_names),
        right=arm_state(right_names),
        stamp_ns=stamp.sec * _NANOSECONDS_PER_SECOND + stamp.nanosec,
        unknown_names=tuple(name for name in index_of if name not in cell_name_set),
    )


def arms_to_joint_state(
    left_position: ArrayLike,
    right_position: ArrayLike,
    left_names: ArmJointNames,
    right_names: ArmJointNames,
    stamp: Time | None = None,
    velocities: tuple[ArrayLike, ArrayLike] | None = None,
) -> JointState:
    """One JointState naming the left arm's joints, then the right's; effort is left empty.

    ``velocities`` is an optional (left, right) pair. Raises JointStateError listing every
    position/velocity that is not a finite (6,) vector.
    """
    _require_disjoint(left_names, right_names)
    cell_names = (*left_names, *right_names)
    problems: list[str] = []
    position = _arm_pair_vector("position", left_position, right_position, cell_names, problems)
    velocity = (
        np.empty(0)
        if velocities is None
        else _arm_pair_vector("velocity", *velocities, cell_names, problems)
    )
    if problems:
        raise JointStateError("invalid joint values: " + "; ".join(problems))
    return JointState(
        header=Header(stamp=Time() if stamp is None else stamp),
        name=list(cell_names),
        position=position.tolist(),
        velocity=velocity.tolist(),
        effort=[],
    )


def _require_disjoint(left_names: ArmJointNames, right_names: ArmJointNames) -> None:
    shared = set(left_names) & set(right_names)
    if shared:
        raise ValueError(f"left and right arms share joint names: {', '.join(sorted(shared))}")


def _field_values(
    field: str,
    values: Sequence[float],
    name_count: int,
    problems: list[str],
    may_be_empty: bool = True,
) -> np.ndarray:
    """One JointState field as float64 (a view of the message's buffer when it is an array).

    Empty when the field is empty (allowed if ``may_be_empty``) or has the wrong length (then
    appended to ``problems``).
    """
    if may_be_empty and len(values) == 0:
        return np.empty(0)
    if len(values) != name_count:
        expected = f"0 or {name_count}" if may_be_empty else str(name_count)
        problems.append(
            f"{field} has {len(values)} values for {name_count} names, expected {expected}"
        )
        return np.empty(0)
    return np.asarray(values, dtype=np.float64)


def _arm_pair_vector(
    field: str,
    left_values: ArrayLike,
    right_values: ArrayLike,
    cell_names: Sequence[str],
    problems: list[str],
) -> np.ndarray:
    """The (12,) left-then-right vector of one field; its problems are appended to ``problems``."""
    arms = {
        "left": np.asarray(left_values, dtype=np.float64),
        "right": np.asarray(right_values, dtype=np.float64),
    }
    shape_problems = [
        f"{side} {field} has shape {values.shape}, expected ({JOINTS_PER_ARM},)"
        for side, values in arms.items()
        if values.shape != (JOINTS_PER_ARM,)
    ]
    if shape_problems:
        problems.extend(shape_problems)
        return np.empty(0)
    vector = np.concatenate(list(arms.values()))
    problems.extend(_nonfinite_problems(field, vector, cell_names))
    return vector


def _nonfinite_problems(field: str, values: np.ndarray, names: Sequence[str]) -> list[str]:
    """[] when ``values`` (aligned with ``names``) are all finite, else one problem naming them."""
    nonfinite = np.flatnonzero(~np.isfinite(values))
    if nonfinite.size == 0:
        return []
    return [f"non-finite {field} for {', '.join(names[index] for index in nonfinite.tolist())}"]


def _read_only_take(values: np.ndarray, indices: np.ndarray) -> np.ndarray:
    taken = values[indices]
    taken.flags.writeable = False  # the result is a frozen dataclass; keep its arrays frozen too
    return taken
