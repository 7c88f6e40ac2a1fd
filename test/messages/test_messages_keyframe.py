"""The keyframe's wire format: an exact round trip, and every malformed message refused by name."""

import re

import numpy as np
import pytest

from pa_bicoop_ros.keyframe import ArmTarget, BimanualKeyframe
from pa_bicoop_ros.messages.keyframe import (
    KEYFRAME_COORDINATES,
    KeyframeMessageError,
    keyframe_from_message,
    keyframe_to_message,
)


def make_keyframe() -> BimanualKeyframe:
    return BimanualKeyframe(
        left=ArmTarget(np.array([0.2, 0.1, 0.05]), np.array([0.0, 1.0, 0.0, 0.0]), True, False),
        right=ArmTarget(np.array([0.25, -0.1, 0.12]), np.array([0.5, 0.5, 0.5, 0.5]), False, True),
        primary_arm="right",
        primary_probability=0.75,
        stamp_ns=1_700_000_000_123_456_789,
        frame_id="cell",
    )


def test_keyframe_round_trips_exactly():
    keyframe = make_keyframe()
    msg = keyframe_to_message(keyframe)
    assert msg.header.frame_id == "cell"
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1_700_000_000, 123_456_789)
    assert msg.joint_names[:3] == ["left_x", "left_y", "left_z"]
    back = keyframe_from_message(msg)
    for side in ("left", "right"):
        np.testing.assert_array_equal(back.arm(side).position, keyframe.arm(side).position)
        np.testing.assert_array_equal(back.arm(side).quaternion_xyzw, keyframe.arm(side).quaternion_xyzw)
        assert back.arm(side).gripper_closed == keyframe.arm(side).gripper_closed
        assert back.arm(side).ignore_collisions == keyframe.arm(side).ignore_collisions
    assert (back.primary_arm, back.primary_probability) == ("right", 0.75)
    assert back.stamp_ns == keyframe.stamp_ns


def _with_value(name: str, value: float):
    msg = keyframe_to_message(make_keyframe())
    positions = list(msg.points[0].positions)
    positions[KEYFRAME_COORDINATES.index(name)] = value
    msg.points[0].positions = positions
    return msg


@pytest.mark.parametrize(
    ("msg_factory", "message"),
    [
        (lambda: _with_value("left_y", float("nan")), "non-finite keyframe values: left_y"),
        (lambda: _with_value("right_qw", 3.0), "right arm: target quaternion must be a unit"),
        (lambda: _with_value("left_gripper_closed", 0.5), "left_gripper_closed must be 0 or 1"),
        (lambda: _with_value("primary_arm", 2.0), "primary_arm must be 0 (left) or 1 (right)"),
        (lambda: _with_value("primary_probability", 1.5), "primary_probability must be in [0, 1]"),
    ],
)
def test_malformed_keyframes_are_refused(msg_factory, message):
    with pytest.raises(KeyframeMessageError, match=re.escape(message)):
        keyframe_from_message(msg_factory())


def test_wrong_layout_is_refused():
    msg = keyframe_to_message(make_keyframe())
    msg.joint_names = list(reversed(msg.joint_names))
    with pytest.raises(KeyframeMessageError, match="keyframe coordinates must be"):
        keyframe_from_message(msg)
    msg = keyframe_to_message(make_keyframe())
    msg.points = []
    with pytest.raises(KeyframeMessageError, match="exactly one point"):
        keyframe_from_message(msg)
