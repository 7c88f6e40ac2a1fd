"""sensor_msgs/JointState <-> the two arms' joint vectors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from pa_bicoop_ros.messages.joint_state import (
    ArmJointNames,
    JointStateError,
    arms_to_joint_state,
    joint_state_to_arms,
)

LEFT = ArmJointNames.with_prefix("left_")
RIGHT = ArmJointNames.with_prefix("right_")
EXTRA = ("camera_pan", "conveyor")


def cell_message(names: list[str], velocity: bool = True, effort: bool = False) -> JointState:
    """A JointState over ``names`` where every value encodes its joint (position = 0.1 * code)."""
    codes = np.array([joint_code(name) for name in names])
    return JointState(
        header=Header(stamp=Time(sec=7, nanosec=250)),
        name=names,
        position=(0.1 * codes).tolist(),
        velocity=(0.01 * codes).tolist() if velocity else [],
        effort=(-1.0 * codes).tolist() if effort else [],
    )


def joint_code(name: str) -> int:
    ordered = (*LEFT, *RIGHT, *EXTRA)
    return ordered.index(name) + 1


def test_names_with_prefix_follow_the_dofbot_naming() -> None:
    assert LEFT == (
        "left_arm_joint1",
        "left_arm_joint2",
        "left_arm_joint3",
        "left_arm_joint4",
        "left_arm_joint5",
        "left_grip_joint",
    )
    assert RIGHT[0] == "right_arm_joint1" and RIGHT[-1] == "right_grip_joint"


@pytest.mark.parametrize(
    "names, problem",
    [
        (("a", "b", "c", "d", "e"), "6 joint names, got 5"),
        (("a", "b", "c", "d", "e", "a"), "must be unique"),
        (("a", "b", "c", "d", "e", ""), "non-empty strings"),
    ],
)
def test_arm_joint_names_are_validated(names: tuple[str, ...], problem: str) -> None:
    with pytest.raises(ValueError, match=problem):
        ArmJointNames(names)


def test_shuffled_message_with_extra_joints_maps_to_both_arms() -> None:
    names = [*LEFT, *RIGHT, *EXTRA]
    shuffled = [names[index] for index in np.random.default_rng(3).permutation(len(names))]
    state = joint_state_to_arms(cell_message(shuffled, effort=True), LEFT, RIGHT)

    np.testing.assert_allclose(state.left.position, 0.1 * np.arange(1, 7))
    np.testing.assert_allclose(state.right.position, 0.1 * np.arange(7, 13))
    assert state.left.velocity is not None and state.right.effort is not None
    np.testing.assert_allclose(state.left.velocity, 0.01 * np.arange(1, 7))
    np.testing.assert_allclose(state.right.effort, -1.0 * np.arange(7, 13))
    assert state.left.position.dtype == np.float64 and state.left.position.shape == (6,)
    assert set(state.unknown_names) == set(EXTRA)
    assert state.unknown_names == tuple(name for name in shuffled if name in EXTRA)
    assert state.stamp_ns == 7_000_000_250


def test_empty_velocity_and_effort_become_none() -> None:
    state = joint_state_to_arms(cell_message([*RIGHT, *LEFT], velocity=False), LEFT, RIGHT)
    assert state.left.velocity is None and state.right.velocity is None
    assert state.left.effort is None and state.right.effort is None
    assert state.unknown_names == ()


def test_required_velocity_must_be_present() -> None:
    with pytest.raises(JointStateError, match="velocity is empty but required"):
        joint_state_to_arms(cell_message([*LEFT, *RIGHT], velocity=False), LEFT, RIGHT, True)


def test_result_arrays_are_read_only() -> None:
    state = joint_state_to_arms(cell_message([*LEFT, *RIGHT]), LEFT, RIGHT)
    with pytest.raises(ValueError, match="read-only"):
        state.left.position[0] = 1.0


def test_every_problem_is_listed_in_one_error() -> None:
    names = [name for name in (*LEFT, *RIGHT) if name != "left_arm_joint3"]
    names += ["right_arm_joint1", "camera_pan"]
    msg = cell_message(names)
    msg.position[names.index("left_arm_joint1")] = math.nan
    msg.velocity = [0.0] * 3

    with pytest.raises(JointStateError) as raised:
        joint_state_to_arms(msg, LEFT, RIGHT)
    message = str(raised.value)
    assert "duplicate joint names: right_arm_joint1" in message
    assert "left arm joints missing: left_arm_joint3" in message
    assert "right arm joints missing" not in message
    assert "velocity has 3 values for 13 names, expected 0 or 13" in message
    assert "non-finite position for left_arm_joint1" in message


def test_missing_joints_are_listed_per_arm() -> None:
    msg = cell_message([*LEFT[:4], *RIGHT[1:]])
    with pytest.raises(JointStateError) as raised:
        joint_state_to_arms(msg, LEFT, RIGHT)
    message = str(raised.value)
    assert "left arm joints missing: left_arm_joint5, left_grip_joint" in message
    assert "right arm joints missing: right_arm_joint1" in message


def test_empty_position_is_an_error() -> None:
    msg = cell_message([*LEFT, *RIGHT])
    msg.position = []
    with pytest.raises(JointStateError, match="position has 0 values for 12 names, expected 12"):
        joint_state_to_arms(msg, LEFT, RIGHT)


def test_non_finite_velocity_and_effort_of_arm_joints_are_named() -> None:
    names = [*LEFT, *RIGHT]
    msg = cell_message(names, effort=True)
    msg.velocity[names.index("right_grip_joint")] = math.inf
    msg.effort[names.index("left_arm_joint2")] = math.nan
    with pytest.raises(JointStateError) as raised:
        joint_state_to_arms(msg, LEFT, RIGHT)
    message = str(raised.value)
    assert "non-finite velocity for right_grip_joint" in message
    assert "non-finite effort for left_arm_joint2" in message


def test_non_finite_values_of_unknown_joints_are_ignored() -> None:
    names = [*LEFT, *RIGHT, "camera_pan"]
    msg = cell_message(names)
    msg.position[-1] = math.nan
    msg.velocity[-1] = math.nan
    assert joint_state_to_arms(msg, LEFT, RIGHT).unknown_names == ("camera_pan",)


def test_arms_sharing_a_joint_name_are_a_configuration_error() -> None:
    with pytest.raises(ValueError, match="share joint names: left_grip_joint"):
        joint_state_to_arms(cell_message([*LEFT]), LEFT, ArmJointNames((*RIGHT[:5], LEFT[5])))


def test_arms_to_joint_state_round_trips() -> None:
    left, right = np.linspace(-1.0, 1.0, 6), np.linspace(2.0, 3.0, 6)
    velocities = (np.full(6, 0.5), np.arange(6.0))
    stamp = Time(sec=2, nanosec=5)
    msg = arms_to_joint_state(left, right, LEFT, RIGHT, stamp=stamp, velocities=velocities)
    assert list(msg.name) == [*LEFT, *RIGHT]
    assert len(msg.effort) == 0

    state = joint_state_to_arms(msg, LEFT, RIGHT)
    np.testing.assert_array_equal(state.left.position, left)
    np.testing.assert_array_equal(state.right.position, right)
    np.testing.assert_array_equal(state.left.velocity, velocities[0])
    np.testing.assert_array_equal(state.right.velocity, velocities[1])
    assert state.left.effort is None
    assert state.stamp_ns == 2_000_000_005


def test_arms_to_joint_state_without_velocities_leaves_them_empty() -> None:
    msg = arms_to_joint_state([0.0] * 6, [1.0] * 6, LEFT, RIGHT)
    assert len(msg.velocity) == 0
    assert joint_state_to_arms(msg, LEFT, RIGHT).right.velocity is None


def test_arms_to_joint_state_lists_every_invalid_input() -> None:
    left = [0.0, 0.0, math.nan, 0.0, 0.0, 0.0]
    with pytest.raises(JointStateError) as raised:
        arms_to_joint_state(left, [0.0] * 6, LEFT, RIGHT, velocities=([0.0] * 6, [0.0] * 5))
    message = str(raised.value)
    assert "non-finite position for left_arm_joint3" in message
    assert "right velocity has shape (5,), expected (6,)" in message
