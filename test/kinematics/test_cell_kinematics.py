"""Forward kinematics of the two-arm cell against values computed by hand from the URDF numbers."""

import copy

import numpy as np
import pytest
import yaml

from pa_bicoop_ros.cell import load_cell
from pa_bicoop_ros.configuration import ConfigError
from pa_bicoop_ros.kinematics.cell_model import CellKinematics
from pa_bicoop_ros.kinematics.cell_urdf import build_cell_urdf
from pa_bicoop_ros.resources import default_cell_file

# URDF link lengths (urdf/dofbot.urdf): base->joint1, joint1->shoulder, the two 0.08285 links,
# wrist pitch->wrist roll, wrist roll->gripping point.
SHOULDER_HEIGHT = 0.06605 + 0.04145
ARM_LENGTH = 0.08285 + 0.08285 + 0.07385 + 0.0681


@pytest.fixture(scope="module")
def kinematics():
    return CellKinematics(load_cell())


def test_home_pose_points_straight_up(kinematics):
    poses = kinematics.home_tool_poses()
    np.testing.assert_allclose(poses["left"][:3, 3], [0.0, 0.16, SHOULDER_HEIGHT + ARM_LENGTH], atol=1e-9)
    np.testing.assert_allclose(poses["right"][:3, 3], [0.0, -0.16, SHOULDER_HEIGHT + ARM_LENGTH], atol=1e-9)
    np.testing.assert_allclose(poses["left"][:3, :3], np.eye(3), atol=1e-9)


def test_shoulder_at_90_degrees_reaches_forward_horizontally(kinematics):
    q = np.array([0.0, np.pi / 2 - 1e-4, 0.0, 0.0, 0.0, 0.0])
    poses = kinematics.tool_poses(q, np.zeros(6))
    angle = np.pi / 2 - 1e-4
    expected = [ARM_LENGTH * np.sin(angle), 0.16, SHOULDER_HEIGHT + ARM_LENGTH * np.cos(angle)]
    np.testing.assert_allclose(poses["left"][:3, 3], expected, atol=1e-9)
    np.testing.assert_allclose(poses["left"][:3, 2], [np.sin(angle), 0.0, np.cos(angle)], atol=1e-9)
    # The right arm did not move.
    np.testing.assert_allclose(poses["right"][:3, 3], [0.0, -0.16, SHOULDER_HEIGHT + ARM_LENGTH], atol=1e-9)


def test_base_yaw_and_elbow_compose_by_hand(kinematics):
    yaw, shoulder, elbow = 0.5, 0.3, 0.4
    q = np.array([yaw, shoulder, elbow, 0.0, 1.0, 0.7])  # wrist roll and gripper move no tool point
    poses = kinematics.tool_poses(np.zeros(6), q)
    # In the arm's vertical plane: first link at `shoulder` from vertical, the rest at shoulder+elbow.
    reach = 0.08285 * np.sin(shoulder) + (0.08285 + 0.07385 + 0.0681) * np.sin(shoulder + elbow)
    height = SHOULDER_HEIGHT + 0.08285 * np.cos(shoulder) + (0.08285 + 0.07385 + 0.0681) * np.cos(shoulder + elbow)
    expected = [reach * np.cos(yaw), -0.16 + reach * np.sin(yaw), height]
    np.testing.assert_allclose(poses["right"][:3, 3], expected, atol=1e-9)


def test_rotated_base_pose_moves_the_tool_with_it(tmp_path):
    data = yaml.safe_load(default_cell_file().read_text())
    data["arms"]["left"]["base_pose"] = {"xyz": [0.1, 0.2, 0.05], "quat_xyzw": [0.0, 0.0, 0.5**0.5, 0.5**0.5]}
    path = tmp_path / "cell.yaml"
    path.write_text(yaml.safe_dump(data))
    kinematics = CellKinematics(load_cell(path))
    q = np.array([0.0, np.pi / 2 - 1e-4, 0.0, 0.0, 0.0, 0.0])
    tool = kinematics.tool_poses(q, np.zeros(6))["left"][:3, 3]
    # Base yawed +90 degrees: the arm's forward (+x) is the cell's +y.
    reach = ARM_LENGTH * np.sin(np.pi / 2 - 1e-4)
    np.testing.assert_allclose(tool, [0.1, 0.2 + reach, 0.05 + SHOULDER_HEIGHT + ARM_LENGTH * np.cos(np.pi / 2 - 1e-4)],
                               atol=1e-9)


def test_cell_urdf_prefixes_names_and_applies_cell_limits():
    cell = load_cell()
    urdf = build_cell_urdf(cell)
    for name in cell.joint_names:
        assert f'name="{name}"' in urdf
    kinematics = CellKinematics(cell)
    model = kinematics.model
    joint = model.getJointId("left_arm_joint2")
    assert model.lowerPositionLimit[model.joints[joint].idx_q] == pytest.approx(cell.joint_limits[1].lower)
    assert model.nq == 12


def test_cell_limits_may_not_widen_the_urdf(tmp_path):
    data = copy.deepcopy(yaml.safe_load(default_cell_file().read_text()))
    data["joint_limits"]["grip_joint"]["upper"] = 1.7
    data["arms"]["left"]["servo_calibration"]["grip_joint"]["gain"] = 1.5
    data["arms"]["right"]["servo_calibration"]["grip_joint"]["gain"] = 1.5
    path = tmp_path / "cell.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match="joint_limits.grip_joint.*widens the URDF"):
        build_cell_urdf(load_cell(path))


def test_bad_joint_vectors_are_refused(kinematics):
    with pytest.raises(ValueError, match="left arm: expected 6"):
        kinematics.tool_poses(np.zeros(5), np.zeros(6))
    with pytest.raises(ValueError, match="right arm: joint values must be finite"):
        kinematics.tool_poses(np.zeros(6), np.array([0, 0, np.nan, 0, 0, 0]))
