"""BimanualKeyframe <-> trajectory_msgs/JointTrajectory, the keyframe's wire format.

common_interfaces has no message for "two tool poses plus gripper and collision flags", and a
custom interface package cannot be built from wheels. One JointTrajectory with a single point
carries the whole keyframe atomically: every value is a named coordinate (`left_x`, ...,
`right_gripper_closed`, `primary_arm`), the header carries the cell frame and the stamp of the
observation the keyframe was predicted from. Readable with `ros2 topic echo`, recordable in a bag.
"""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Duration, Time
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from pa_bicoop_ros.cell.config import ARM_SIDES
from pa_bicoop_ros.keyframe import ArmTarget, BimanualKeyframe

_ARM_FIELDS = ("x", "y", "z", "qx", "qy", "qz", "qw", "gripper_closed", "ignore_collisions")
# primary_arm is the paper's xi class: 0 = the left arm is primary, 1 = the right arm.
KEYFRAME_COORDINATES = tuple(f"{side}_{field}" for side in ARM_SIDES for field in _ARM_FIELDS) + (
    "primary_arm",
    "primary_probability",
)
_NANOSECONDS_PER_SECOND = 1_000_000_000


class KeyframeMessageError(ValueError):
    """A message on the keyframe topic that is not a well-formed keyframe."""


def keyframe_to_message(keyframe: BimanualKeyframe) -> JointTrajectory:
    values = []
    for side in ARM_SIDES:
        target = keyframe.arm(side)
        values.extend(target.position)
        values.extend(target.quaternion_xyzw)
        values.extend([float(target.gripper_closed), float(target.ignore_collisions)])
    values.extend([float(ARM_SIDES.index(keyframe.primary_arm)), keyframe.primary_probability])
    seconds, nanoseconds = divmod(keyframe.stamp_ns, _NANOSECONDS_PER_SECOND)
    return JointTrajectory(
        header=Header(stamp=Time(sec=seconds, nanosec=nanoseconds), frame_id=keyframe.frame_id),
        joint_names=list(KEYFRAME_COORDINATES),
        points=[JointTrajectoryPoint(positions=[float(v) for v in values], time_from_start=Duration())],
    )


def keyframe_from_message(msg: JointTrajectory) -> BimanualKeyframe:
    if tuple(msg.joint_names) != KEYFRAME_COORDINATES:
        raise KeyframeMessageError(
            f"keyframe coordinates must be {', '.join(KEYFRAME_COORDINATES)}; got {list(msg.joint_names)}"
        )
    if len(msg.points) != 1:
        raise KeyframeMessageError(f"a keyframe has exactly one point, got {len(msg.points)}")
    values = np.asarray(msg.points[0].positions, dtype=np.float64)
    if values.shape != (len(KEYFRAME_COORDINATES),):
        raise KeyframeMessageError(f"expected {len(KEYFRAME_COORDINATES)} values, got {values.size}")
    bad = [name for name, value in zip(KEYFRAME_COORDINATES, values) if not np.isfinite(value)]
    if bad:
        raise KeyframeMessageError(f"non-finite keyframe values: {', '.join(bad)}")
    targets = {}
    for index, side in enumerate(ARM_SIDES):
        chunk = values[index * len(_ARM_FIELDS):(index + 1) * len(_ARM_FIELDS)]
        try:
            targets[side] = ArmTarget(
                position=chunk[0:3],
                quaternion_xyzw=chunk[3:7],
                gripper_closed=_flag(chunk[7], f"{side}_gripper_closed"),
                ignore_collisions=_flag(chunk[8], f"{side}_ignore_collisions"),
            )
        except ValueError as error:
            raise KeyframeMessageError(f"{side} arm: {error}") from None
    primary_index, probability = values[-2:]
    if primary_index not in (0.0, 1.0):
        raise KeyframeMessageError(f"primary_arm must be 0 (left) or 1 (right), got {primary_index:g}")
    if not 0.0 <= probability <= 1.0:
        raise KeyframeMessageError(f"primary_probability must be in [0, 1], got {probability:g}")
    stamp = msg.header.stamp
    return BimanualKeyframe(
        left=targets["left"],
        right=targets["right"],
        primary_arm=ARM_SIDES[int(primary_index)],
        primary_probability=float(probability),
        stamp_ns=stamp.sec * _NANOSECONDS_PER_SECOND + stamp.nanosec,
        frame_id=msg.header.frame_id,
    )


def _flag(value: float, name: str) -> bool:
    if value not in (0.0, 1.0):
        raise KeyframeMessageError(f"{name} must be 0 or 1, got {value:g}")
    return bool(value)
